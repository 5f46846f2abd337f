"""State representations the agents compose: the interface and the identity
(``base``), Flax modules (``modules``), losses (``losses``), the paper's baselines SPR
(``spr``) and TD3-Ni (``ni``), and the registry from a config (``registry``).
AmelPred itself, the paper's method, is ``jaxogn.amelpred``.
"""
