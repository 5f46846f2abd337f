"""The vehicle: Crazyflie parameters (``vehicle``), the rigid body (``dynamics``) and the
MuJoCo XLA backend (``mjx_backend``, model in ``assets/``). Imports nothing above ``validation``.
"""
