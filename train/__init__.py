"""Pure-JAX PPO trainer for jaxheat (PureJaxRL shape: ``make_train(config) -> train(key)``)."""

from train.config import PPOConfig
from train.trainer import make_train, make_trainer

__all__ = ["PPOConfig", "make_train", "make_trainer"]
