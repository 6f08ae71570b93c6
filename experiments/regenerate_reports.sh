#!/usr/bin/env bash
# Regenerate every committed report under reports/ from the code as it is.
# The only command that publishes: each run asks for it (run.publish=true), which
# needs a clean commit (commit the code first; the reports then carry that commit).
# Every published run is repeated by a second, independent integrator (sim.crosscheck=bdf, flexlab's
# own C BDF at rtol/100) so each report says whether a verdict is fragile; a Monte Carlo job's rows
# are not cross-checked; a falsification job cross-checks its replayed counterexamples with CVODES (its
# searches run on BDF).  Run from the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."
run() { echo "+ python -m flexlab $*"; python -m flexlab "$@" run.publish=true > /dev/null; }
checked() { run "$@" sim.crosscheck=bdf; }

checked +experiment=paper                                                        # reports/paper
checked +experiment=observer_check run.publish_dir=reports/observer_check        # reports/observer_check
checked +experiment=paper sim.T=200 run.name=paper_T200 run.publish_dir=reports/paper_T200
checked +experiment=paper controller.tau3=0.01 controller.tau4=0.01 run.name=paper_all_tau_fast run.publish_dir=reports/paper_all_tau_fast
checked +experiment=baselines                                                    # reports/baselines
checked +experiment=baselines_quanser                                            # reports/baselines_quanser
checked +experiment=twolink                                                  # reports/twolink
checked +experiment=baselines_twolink                                        # reports/baselines_twolink
for a in tau rbf nn gains adaptation observer controllers; do
  checked -m +experiment=ablate_$a                                               # reports/ablations/<a>
done
run +experiment=montecarlo                                                   # reports/montecarlo
run +experiment=falsify_schemes sim.crosscheck=cvodes                        # reports/falsification (NN-DSC, ESO, backstepping; replays cross-checked by CVODES)
run +experiment=semiglobal                                                   # reports/semiglobal
fair=$(mktemp -d)/fair_comparison
checked +experiment=fair_comparison hydra.run.dir=$fair                      # reports/fair_comparison
# The scenarios comparison runs at the gains the fair comparison tuned for 15.5 N m, committed as
# conf/controller/*_tuned_15.5.yaml; stop here if this fair comparison tuned others (copy them first).
python experiments/check_tuned_options.py $fair/gains/paper_budget_15.5.yaml
checked +experiment=scenarios comparison.budget=15.5                          # reports/scenarios
if [ "${1:-}" != "--no-bench" ]; then
  echo "+ python -m flexlab.bench --publish"; python -m flexlab.bench --publish > /dev/null   # reports/bench
fi
