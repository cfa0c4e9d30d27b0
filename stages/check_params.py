"""Stage `check_params`: validate the whole params.yaml (every section, key and value) on every
`dvc repro` (dvc.yaml: always_changed), so a typo fails the run even where DVC would skip every
stage. The same check as `have check-params`; a bad file exits 2 with one line naming the key."""

import sys

from have.cli import main

if __name__ == "__main__":
    sys.exit(main(["check-params", "--params", "params.yaml"]))
