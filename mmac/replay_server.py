"""The live replay's server: meshcat's ZeroMQ-to-websocket bridge, listening on one host.

meshcat's own server (``meshcat.servers.zmqserver``) serves its viewer on every network
interface (tornado's ``listen`` without an address). This one binds its web server to
the host it is given (loopback unless :func:`mmac.replay.serve` is told otherwise),
keeps its ZeroMQ socket on loopback, and serves mmac's live page at ``/mmac/`` (the
viewer with the status overlay), from the file named by ``--page``.

Run by :func:`mmac.replay.serve` as ``python -m mmac.replay_server --host H --page FILE``;
it prints ``zmq_url=...`` and ``web_url=...`` as meshcat's server does.
"""

from __future__ import annotations

import argparse
import socket

import tornado.web
from meshcat.servers.zmqserver import ZMQWebSocketBridge

#: Hosts that mean "every interface".
WILDCARDS = ("", "0.0.0.0", "::")


class _Page(tornado.web.RequestHandler):
    def initialize(self, page: str):
        self.page = page

    def get(self):
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        with open(self.page, encoding="utf-8") as f:
            self.write(f.read())


class Bridge(ZMQWebSocketBridge):
    """meshcat's bridge whose web server listens on ``host`` only, and serves ``page``."""

    def __init__(self, *, host: str, page: str):
        self.listen_host, self.page = host, page
        super().__init__(host="127.0.0.1")  # the ZeroMQ socket: loopback
        shown = socket.gethostname() if host in WILDCARDS else host
        shown = f"[{shown}]" if ":" in shown else shown
        self.web_url = f"http://{shown}:{self.fileserver_port}/mmac/"

    def make_app(self):
        host = self.listen_host

        class App(tornado.web.Application):
            def listen(self, port, address=None, **kwargs):
                return super().listen(port, address=host, **kwargs)

        base = super().make_app()
        return App([(r"/mmac/", _Page, {"page": self.page}), *base.wildcard_router.rules])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--page", required=True)
    args = parser.parse_args(argv)
    bridge = Bridge(host=args.host, page=args.page)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
