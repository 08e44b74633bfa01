"""Stage `config`: compose conf/ for one scene and write one resolved file per stage.

    python stages/config.py <scene>

DVC hashes data/config/<scene>/<stage>.yaml as a dependency of <stage>@<scene>, so a change to any
key (including one reached through interpolation) re-runs exactly the stages that read it.
"""

import argparse
import sys

import _stage  # noqa: F401  (this checkout's pwtf first on sys.path)

from pwtf.config import write_stage_configs
from pwtf.io import StageError
from pwtf.paths import ScenePaths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("scene")
    args = parser.parse_args(argv)
    paths = ScenePaths(args.scene)
    try:
        written = write_stage_configs(args.scene, paths.stage_config("x").parent)
    except StageError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(f"[config] {args.scene}: wrote {len(written)} stage configs to {written[0].parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
