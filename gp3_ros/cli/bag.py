"""``gp3 bag``: look at a recording without writing code.

``gp3 bag info FILE|DIR`` prints what ``ros2 bag info`` prints (files, size, duration, start and
end, message count, chunk compression, per topic: type, count, rate) plus any span a dead recorder
left missing; ``--json`` prints it as one object. ``gp3 bag render FILE --out run.mp4`` draws the
recording as a video (the planner's BEV composite with the predicted paths, future occupancy and
route over it, the command, speed, infractions and route ends), from the recording alone;
``--frames DIR`` writes PNG frames too. See docs/recording.md.
"""

from __future__ import annotations

from pathlib import Path

from gp3_ros.cli.common import (add_json_flag, emit_json, float_range, int_range, log,
                                progress)
from gp3_ros.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("bag", help="look at a recording: info, render to video",
                       description=__doc__.split("\n\n")[1])
    bsub = p.add_subparsers(dest="bag_command", metavar="<bag command>", required=True)
    i = bsub.add_parser("info", help="topics, types, counts, rates, duration, size, compression",
                        description="What a recording (a .mcap file or a rosbag2 bag directory) "
                                    "holds, from its summaries, like ros2 bag info.")
    i.add_argument("path", type=Path, help="a .mcap file or a rosbag2 bag directory")
    add_json_flag(i)
    i.set_defaults(func=run_info)
    r = bsub.add_parser("render", help="the recording as a video (mp4) and/or PNG frames",
                        description="Draw every recorded step: BEV composite, predicted paths, "
                                    "future occupancy, route, command, speed and infractions. "
                                    "Reads only the recording (no SUMO, no model).")
    r.add_argument("path", type=Path, help="a .mcap file or a rosbag2 bag directory")
    r.add_argument("--out", type=Path, default=None, help="the video to write (.mp4)")
    r.add_argument("--frames", type=Path, default=None,
                   help="also write each frame as PNG into this directory")
    r.add_argument("--start", type=float_range(0.0), default=0.0,
                   help="first second to draw, from the recording's start (default 0)")
    r.add_argument("--end", type=float_range(0.0), default=None,
                   help="last second to draw, from the recording's start (default: the end)")
    r.add_argument("--every", type=int_range(1), default=1,
                   help="draw every N-th step (default 1: every 0.1 s step)")
    r.add_argument("--scale", type=int_range(1, 8), default=3,
                   help="pixels per BEV pixel (default 3)")
    r.add_argument("--observation-config", type=Path, default=None,
                   help="the observation.yaml the stack ran with (its run directory has it; "
                        "default config/observation.yaml)")
    add_json_flag(r)
    r.set_defaults(func=run_render)


def run_info(args) -> int:
    # mcap (via gp3_ros.recording): loaded on first use, not at import
    from gp3_ros.recording.info import bag_info, format_info

    info = bag_info(args.path)
    if args.json:
        emit_json(info)
    else:
        print(format_info(info))
    return 0


def run_render(args) -> int:
    # mcap (via gp3_ros.recording): loaded on first use, not at import
    from gp3_ros.recording.render import render_recording

    if args.out is None and args.frames is None:
        raise InputError("gp3 bag render: give --out run.mp4 and/or --frames DIR")
    if args.end is not None and args.end <= args.start:
        raise InputError(f"--end {args.end} must be after --start {args.start}")
    bar = progress(None, desc="frames")
    result = render_recording(args.path, args.out, args.frames, start_s=args.start,
                              end_s=args.end, every=args.every, scale=args.scale,
                              observation_config=args.observation_config,
                              on_frame=lambda n: bar.update(1))
    bar.close()
    log(f"gp3 bag render: {result['frames']} frames -> "
        f"{result['out'] or ''}{' ' if result['out'] and result['frames_dir'] else ''}"
        f"{result['frames_dir'] or ''}")
    if args.json:
        emit_json(result)
    return 0
