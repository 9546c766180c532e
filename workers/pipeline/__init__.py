"""The glue between the stages, once: plain functions over files and arrays.

- `expert`: human drives -> expert choice -> DriverGP -> HumanReference + RSI states;
- `training`: the real simulator, reward and expert around a `workers.rl` Trainer;
- `evaluation`: the one-car evaluation env; drive a policy or a checkpoint N rounds and
  compare it with the human.

The CLI, the benchmarks and the job kinds call these; a job kind only loads its inputs
from the database, calls the pipeline and stores the answer. Importing this package is
cheap: each module imports torch, the simulator and the GP inside its functions.
"""
