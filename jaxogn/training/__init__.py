"""The compiled, seed-parallel train loop (``trainer``), the run axis over devices and
hosts (``distributed``), sweeps (``sweep``), the evaluation protocol (``evaluate``) and
its metrics (``metrics``). Imports the env, agents, representations and replay.
"""
