"""policy: Gymnasium capture environment, staged reward and PPO training.

Built by issue 5; empty so far.
"""
