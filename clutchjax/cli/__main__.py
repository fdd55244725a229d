"""``python -m clutchjax.cli``: the command line (as ``python -m clutchjax``)."""

from .main import run

if __name__ == "__main__":
    run()
