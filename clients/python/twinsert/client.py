"""Blocking client: Client.connect(host, port).call(method, **params)."""

import collections
import itertools
import json
import socket
import time

# Server error codes (protocol/jsonrpc.hpp) by name.
ERROR_KINDS = {
    -32700: "parse_error",
    -32600: "invalid_request",
    -32601: "method_not_found",
    -32602: "invalid_params",
    -32603: "internal_error",
    -32000: "busy",
    -32001: "unauthorized",
    -32002: "infeasible",
    -32003: "backend_fault",
    -32004: "cancelled",
    -32005: "not_found",
    -32006: "not_supported",
    -32007: "line_too_long",
}


class TwinsertError(Exception):
    """An error response from the server (or a broken connection, code None)."""

    def __init__(self, code, message, kind=None, data=None):
        super().__init__(message)
        self.code = code
        self.message = message
        self.kind = kind or ERROR_KINDS.get(code, "unknown" if code is not None else "connection")
        self.data = data

    def __str__(self):
        return "%s (%s): %s" % (self.kind, self.code, self.message)


class Client:
    """One connection to a twinsert server."""

    def __init__(self, sock):
        self._sock = sock
        self._file = sock.makefile("rb")
        self._ids = itertools.count(1)
        self._pending = {}  # responses that arrived for other ids
        self._notes = collections.deque()

    @classmethod
    def connect(cls, host="127.0.0.1", port=7420, timeout=10.0, token=None):
        sock = socket.create_connection((host, port), timeout=timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = cls(sock)
        if token is not None:
            client.call("auth", token=token)
        return client

    def close(self):
        try:
            self._file.close()
        finally:
            self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- wire
    def send(self, method, params=None, id=None):
        """Sends one request (or a notification when id is None) without waiting."""
        msg = {"jsonrpc": "2.0", "method": method, "params": params or {}}
        if id is not None:
            msg["id"] = id
        self.send_raw((json.dumps(msg) + "\n").encode("utf-8"))

    def send_raw(self, data):
        self._sock.sendall(data)

    def read_message(self, timeout=None):
        """Next message from the server (response or notification), or None on timeout."""
        self._sock.settimeout(timeout)
        try:
            line = self._file.readline()
        except socket.timeout:
            return None
        finally:
            self._sock.settimeout(None)
        if not line:
            raise TwinsertError(None, "connection closed by the server")
        return json.loads(line.decode("utf-8"))

    def response(self, id, timeout=None):
        """Waits for the response with this id; queues notifications and other responses."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while id not in self._pending:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if left is not None and left == 0.0:
                raise TwinsertError(None, "no response to request %r within %.1f s" % (id, timeout), kind="timeout")
            msg = self.read_message(left)
            if msg is None:
                continue
            if "id" in msg and ("result" in msg or "error" in msg):
                self._pending[msg["id"]] = msg
            else:
                self._notes.append(msg)
        return self._pending.pop(id)

    def call(self, method, timeout=None, **params):
        """Calls a method and returns its result; raises TwinsertError for an error response."""
        id = next(self._ids)
        self.send(method, params, id)
        msg = self.response(id, timeout)
        if "error" in msg:
            err = msg["error"]
            data = err.get("data")
            kind = data.get("kind") if isinstance(data, dict) else None
            raise TwinsertError(err.get("code"), err.get("message", ""), kind, data)
        return msg["result"]

    # --- conveniences
    def info(self):
        return self.call("server.info")

    def state(self):
        return self.call("cell.state")

    def describe(self):
        return self.call("cell.describe")

    def insert(self, arm, assembly=None, goal=None, parameters=None, strategy=None):
        """Starts an insertion job at the current pose; returns its id."""
        params = {"arm": arm}
        if assembly is not None:
            params["assembly"] = assembly
        if goal is not None:
            params["goal"] = goal
        if parameters is not None:
            params["parameters"] = parameters
        if strategy is not None:
            params["strategy"] = strategy
        return self.call("insert", **params)["id"]

    def plan(self, assembly, initial=None, goal=None, options=None, include_steps=True, timeout=120.0):
        """Plans the assembly job (grasp sequence, handovers, motions); returns the plan result with
        "plan_id". initial: {"mating": pose, "assembly": pose}, default the twin's part poses; a pose
        is {"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}."""
        params = {"assembly": assembly, "include_steps": include_steps}
        if initial is not None:
            params["initial"] = initial
        if goal is not None:
            params["goal"] = goal
        if options is not None:
            params["options"] = options
        return self.call("plan", timeout=timeout, **params)

    def execute(self, plan_id):
        """Runs a stored plan on the backend (no insertion); returns the job id."""
        return self.call("execute", plan_id=plan_id)["id"]

    def assemble(self, assembly, initial=None, goal=None, options=None, parameters=None, strategy=None,
                 timeout=120.0):
        """Plans, executes and inserts: the whole job. Returns the answer with the job "id" and "plan_id"."""
        params = {"assembly": assembly, "include_steps": False}
        for key, value in (("initial", initial), ("goal", goal), ("options", options),
                           ("parameters", parameters), ("strategy", strategy)):
            if value is not None:
                params[key] = value
        return self.call("assemble", timeout=timeout, **params)

    def status(self, job):
        return self.call("job.status", id=job)

    def jobs(self, state=None):
        params = {} if state is None else {"state": state}
        return self.call("job.list", **params)["jobs"]

    def cancel(self, job):
        return self.call("job.cancel", id=job)

    def wait(self, job, timeout=60.0):
        """Blocks until the job is finished or timeout seconds pass; returns its record
        (with "timed_out")."""
        return self.call("job.wait", timeout=timeout + 10.0, id=job, timeout_s=timeout)

    def trace(self, job, page=5000):
        """All trace samples of a job, fetched page by page."""
        samples, offset = [], 0
        while True:
            r = self.call("job.trace", id=job, offset=offset, limit=page)
            samples.extend(r["samples"])
            offset += len(r["samples"])
            if not r["samples"] or offset >= r["total"]:
                return samples

    def subscribe(self, events=("job",), state_rate_hz=None):
        params = {"events": list(events)}
        if state_rate_hz is not None:
            params["state_rate_hz"] = state_rate_hz
        return self.call("subscribe", **params)

    def unsubscribe(self, events=None):
        return self.call("unsubscribe", **({} if events is None else {"events": list(events)}))

    def notifications(self, timeout=0.0):
        """Yields queued notifications, then any that arrive within timeout seconds."""
        deadline = time.monotonic() + timeout
        while True:
            while self._notes:
                yield self._notes.popleft()
            left = deadline - time.monotonic()
            if left <= 0:
                return
            msg = self.read_message(left)
            if msg is None:
                return
            if "id" in msg and ("result" in msg or "error" in msg):
                self._pending[msg["id"]] = msg
            else:
                self._notes.append(msg)
