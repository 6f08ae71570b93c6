# Quanser SRV02 + Rotary Flexible Joint (ROTFLEX) class, mounted so gravity acts on the arm (K/I = 352, K/J = 721).
# Sources (Quanser's own parameter script and manuals):
# - K: Quanser `config_rotflex.m` (SRV02 Rotary Flexible Joint setup files, 2010):
#   Ks = 2R/D^1.5 (D d - R r^2) Fr + 2R/D^1.5 (D^1.5 d - D L d + R r^2 L) K_spring with the
#   default medium spring (E0240-026-1250: L = 1.25 in, Fr = 1.33 N, K = 0.368*850 N/m),
#   hub position A (d = 1.25 in), arm anchor 2 (R = 3.5 in), r = 1.25 in  ->  Ks = 1.514 N m/rad.
#   (The nine spring/hub/anchor settings of the medium spring span 0.89..1.69 N m/rad.)
# - I: same script: main arm 64 g, 11.75 in, J = m l^2/3 = 1.90e-3 kg m^2, plus the 30-g,
#   6-in short arm at 11 in (parallel axis): Jarm = 4.30e-3 kg m^2.
# - J: motor-side (load-shaft equivalent) inertia of the SRV02 in the high-gear configuration,
#   Jeq ~ 2.1e-3 kg m^2 (Quanser SRV02 User Manual, order of magnitude; not re-measured here).
# - MgL = m g h with the same arms: g (0.064 kg * 0.149 m + 0.03 kg * 0.279 m) = 0.176 N m.
#   Quanser mounts the joint horizontally (MgL = 0); 0.176 is the vertical mounting of the
#   same arm, the Spong-model case this project studies.
# Input u is the torque on the load shaft [N m]; viscous damping (Barm = 0 in Quanser's script)
# is neglected, as in the paper's model.
defaults:
  - single_link_schema
  - _self_
kind: single_link
name: quanser_rotflex
I: 0.0043
J: 0.0021
K: 1.514
MgL: 0.176
x0: [0.0, 0.0, 0.0, 0.0]
source: "Quanser config_rotflex.m (Ks, Jarm: medium spring, hub A, anchor 2, short arm at 11 in); SRV02 User Manual (Jeq, high gear); MgL = m g h of the same arms"
