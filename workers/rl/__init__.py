"""PPO with a mixture-density policy (the paper's Methods E-F): networks, PPO, training.

Importing the package itself is cheap; its modules (networks, ppo, train, ...) import torch,
so the CLI and the job service import those inside their handlers. The learner knows the
env API and the reward protocol only; `workers.pipeline` wires it to the simulator, the
expert and the human comparison.
"""
