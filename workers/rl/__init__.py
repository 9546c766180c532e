"""PPO with a mixture-density policy (the paper's Methods E-F): networks, PPO, training.

Heavy: importing this package imports torch. The CLI and the job service import it inside
their handlers only.
"""
