"""Runs on disk: run directories (``rundir``), checkpoints (``checkpoints``), the host
loop that trains, evaluates and resumes (``runner``) and the paper's grid (``grid``).
"""
