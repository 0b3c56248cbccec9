"""``python -m gcf_mesh``: the same command line as ``gcf-mesh``."""

from gcf_mesh.cli import app

app(prog_name="gcf-mesh")
