"""The object-goal navigation task: targets, actions and limits (``params``), the
observations and virtual target sensors (``sensors``) and the reward (``reward``).
Imports ``sim`` only.
"""
