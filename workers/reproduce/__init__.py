"""`drivelab reproduce`: the paper's whole study with one command, and its report.

The plan is data, the execution is not:
- `profiles`: what a study runs (`quick`, `paper`): seeds, steps, rounds, which variants;
- `plan`: a profile -> the list of trainings and evaluations, each with its TrainConfig
  overrides; variants that the learner cannot express yet are kept in the plan as skipped,
  with the reason, so the report says what was not run and why;
- `local` (in-process, through `workers.pipeline`) and `service` (jobs queued through the
  REST API, so the dashboard shows the study live) execute a plan into `results`;
- `claims` (the paper's claims beside our numbers, intervals over seeds), `figures`
  (the paper's Figs 7-11 reproduced) and `report` (DIR/report.html, report.json, *.png).

Importing this package is cheap: torch, the simulator and matplotlib load inside functions.
"""
