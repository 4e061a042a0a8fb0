"""quad_env: fast batched quadrotor simulation and Gymnasium environments."""

from quad_env.params import QuadrotorParams

__all__ = ["QuadrotorParams"]
__version__ = "0.1.0"
