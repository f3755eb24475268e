#!/usr/bin/python3
"""A small RTSP server for the stream tests (GStreamer's RTSP server, from Debian's
gir1.2-gst-rtsp-server-1.0 and python3-gi; run it with /usr/bin/python3).

Serves the JPEG frames `DIR/frame-0000.jpg`, `frame-0001.jpg`, ... of each `--mount
NAME=DIR` as H.264 (x264enc, constrained baseline, no B-frames, a key frame every second)
at `--fps` frames a second, looping, on rtsp://127.0.0.1:PORT/NAME. Each client gets a
pipeline of its own, from frame 0, so a frame's RTP time since the session's start says
which file it is (index = round(t * fps) mod the number of frames). Prints `ready` on
stdout once it listens; stops on SIGTERM or SIGINT.
"""

import argparse
import signal
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtspServer  # noqa: E402


def pipeline(frames: str, fps: int) -> str:
    return (
        f'( multifilesrc location="{frames}/frame-%04d.jpg" index=0 loop=true '
        f'caps="image/jpeg,framerate={fps}/1" ! jpegdec ! videoconvert ! '
        "video/x-raw,format=I420 ! "
        f"x264enc tune=zerolatency speed-preset=ultrafast bframes=0 key-int-max={fps} ! "
        "video/x-h264,profile=constrained-baseline ! "
        "rtph264pay name=pay0 pt=96 config-interval=-1 )"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--mount", action="append", required=True, metavar="NAME=DIR")
    ap.add_argument("--fps", type=int, default=5)
    args = ap.parse_args()
    Gst.init(None)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(str(args.port))
    mounts = server.get_mount_points()
    for m in args.mount:
        name, _, frames = m.partition("=")
        factory = GstRtspServer.RTSPMediaFactory()
        factory.set_launch(pipeline(frames, args.fps))
        factory.set_shared(False)
        mounts.add_factory("/" + name, factory)
    if server.attach(None) == 0:
        print(f"cannot listen on 127.0.0.1:{args.port}", file=sys.stderr)
        return 1
    loop = GLib.MainLoop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        GLib.unix_signal_add(GLib.PRIORITY_DEFAULT, sig, loop.quit)
    print("ready", flush=True)
    loop.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
