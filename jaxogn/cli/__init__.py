"""The ``jaxogn`` command line: every argparse parser lives here; library modules expose
functions only.
"""
