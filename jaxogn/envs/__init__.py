"""Front ends of the OGN env (``jaxogn.env``): auto-reset wrappers (``wrappers``), the
scripted expert (``expert``) and the gymnasium single and vector envs (``gym_env``).
"""
