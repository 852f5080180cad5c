"""`uasnet train --help` names every algorithm the learners offer."""

from __future__ import annotations

import argparse

from policies.learners import runs
from uasnet.commands import train


def test_the_help_of_algo_names_every_algorithm() -> None:
    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    text = next(a.help for a in parser._actions if "--algo" in a.option_strings) or ""
    assert {name for name in runs.ALGORITHMS} == {
        w.strip(",;") for w in text.replace(":", " ").split() if w.strip(",;") in runs.ALGORITHMS
    }
