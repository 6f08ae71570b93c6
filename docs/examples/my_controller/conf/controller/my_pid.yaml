# A user's controller (my_pid.py beside conf/): PD on the motor side with gravity compensation, plus integral action.
defaults:
  - my_pid_schema   # stored in Hydra's ConfigStore by register_controller when my_pid.py is imported
  - _self_
name: my_pid
kp: 100.0
kd: 20.0
ki: 10.0
feedback: observer   # observer: the Luenberger estimate; state: the true state
