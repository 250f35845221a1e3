"""Write a planar arm of 2 to 8 links as an MJCF file, to read, edit or train by path.

    python -m arm_mj.generate --links 5 --out five_link.xml
    python -m arm_mj.generate --links 4 --lengths 0.2 0.15 0.1 0.05 --out my_arm.xml
    python -m arm_mj.train --model my_arm.xml

The bundled names two_link ... eight_link need no file: --model five_link builds
the same arm (links of 0.1 m) in memory. The file is self-contained (the shared
defaults of assets/common.xml are written into it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from arm_mj.run.cli_support import OneLineParser, non_empty, positive_float, reports_errors


@reports_errors
def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m arm_mj.generate", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--links", type=int, required=True, choices=range(2, 9), metavar="{2..8}",
                        help="number of links (and joints)")
    parser.add_argument("--lengths", type=positive_float, nargs="+", metavar="M",
                        help="each link's length in metres, base to finger (default 0.1 each)")
    parser.add_argument("--out", required=True, type=non_empty, help="the .xml file to write")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.suffix != ".xml":
        parser.error(f"--out {out} must end in .xml")
    if out.exists():
        parser.error(f"--out {out} exists: remove it or name another file (nothing is overwritten)")
    if args.lengths is not None and len(args.lengths) != args.links:
        parser.error(f"--links {args.links} needs {args.links} --lengths, got {len(args.lengths)}")

    from arm_mj.render.gl import ignore_gl_setting
    from arm_mj.run.rundir import check_not_run_file

    check_not_run_file(out)
    ignore_gl_setting()  # renders nothing: MUJOCO_GL is no concern of it (MuJoCo reads it at import)
    from arm_mj.env.generate import write_arm
    from arm_mj.env.models import load_arm

    write_arm(out, args.links, args.lengths)
    arm = load_arm(out, "kinematic")  # what the task will read back: a check, and the summary
    print(f"wrote {out}: {arm.n_joints} links of {', '.join(f'{x:g}' for x in arm.link_lengths)} m, "
          f"reach {arm.reach:g} m, joints {', '.join(arm.joint_names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
