"""The paper's experiments on synthetic cities (`rewag eval`), as a function.

    import rewag, rewag.eval
    model = rewag.Model.load("models/synthetic-bins16-120m.safetensors")
    arms = rewag.eval.run("kitti", model, runs=3)
    print(arms[0]["mean"]["final_error"])
"""

from ._rewag import run

__all__ = ["run"]
