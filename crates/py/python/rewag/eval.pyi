from ._rewag import run as run
