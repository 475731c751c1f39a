"""Fast replay: a whole log through the bridge's checks and the estimator in vectorised passes.

``replay_fast`` gives what ``replay.replay`` gives frame by frame (the bridge, its counters,
flags, CSV rows, poses, covariance) for mappings ``supports`` accepts:

1. the log is read once (``replay.read_log``: the same damage reporting) and the frames are
   grouped by arbitration id;
2. per message, the length and checksum checks run on all frames at once
   (``Codec.check_many``) and the payloads are decoded at once (``fastdecode.MessageDecoder``);
3. the gate is evaluated on a run of frames under the hypothesis that every earlier frame of the
   run was accepted (sensor-clock unwrapping, duplicate, late, time step, reception gap, speed
   and tick bounds, counter gaps, stale transitions, grouping into samples, sample-and-hold of
   aux signals). The run ends at the first frame the hypothesis fails for; that frame and the
   ones after it go through the bridge's own sequential code (``on_message_received``) until
   the gate holds no rejected candidates and no pending resync gap, then the next run starts
   from the bridge's state: rejections, resyncs, clock jumps and outages are resolved by the
   very code of the live path;
4. the samples of a run go to ``EncoderOdometry.run``: poses and covariance through the
   compiled recurrence, which does the operations of the per-sample ``update`` in the same
   order (bit-equal results, see docs/can_speed.md); with a ``[gyro]`` to ``GyroOdometry.run``
   (the EKF's compiled scalar recurrence, ``update``'s step: bit-equal too), with the yaw rate of
   each step and direction-signed pulse counts vectorised.
"""

from __future__ import annotations

import itertools
import math
import operator
from pathlib import Path

import numpy as np

from wmr_fmu.models.odometry import EncoderOdometry, tick_bound

from .bridge import CAN_ERR_BUSOFF, _MAX_PENDING, OdometryBridge, Sample
from .fastdecode import MessageDecoder
from .mapping import BridgeMap

CHUNK = 16384        # frames evaluated per vectorised run (a run ends earlier at a rejected frame)
SEQUENTIAL_MIN = 8   # frames given to the sequential code after a rejected one before the next run


def supports(bmap: BridgeMap, estimator=None) -> str | None:
    """None if the fast path can replay ``bmap``, else why not (one line)."""
    est = bmap.estimator() if estimator is None else estimator
    base = getattr(est, "odo", est)
    if not isinstance(base, EncoderOdometry):
        return f"the estimator {type(est).__name__} is not wheel odometry"
    if not isinstance(est, EncoderOdometry) and getattr(bmap, "gyro", None) is None:
        return f"the estimator {type(est).__name__} without a [gyro]"
    for m in bmap.input_messages:
        msg = bmap.message(m)
        if msg.is_multiplexed():
            return f"message {m} is multiplexed (decoded frame by frame)"
        if any(s.is_float for s in msg.signals if s.name in _used(bmap, m)):
            return f"message {m} has an IEEE float input signal"
    if base.bits > 62:
        return f"counters of {base.bits} bits (the vectorised tick gate works in int64)"
    return None


def _used(bmap, m) -> set:
    p = bmap.protection[m]
    out = {w.signal for w in bmap.wheels if w.message == m} | {a.signal for a in bmap.aux if a.message == m}
    return out | {s for s in (p.counter, p.timestamp) if s}


def _decode(message, pay) -> dict:
    """{signal: raw int64 (or float) array} of the (n, length) payloads, like cantools'
    unscaled decode: classic frames through one 64-bit word per frame, others bit by bit."""
    n, L = pay.shape
    if L > 8 or any(s.is_float for s in message.signals) or any(s.length > 63 for s in message.signals):
        raw = MessageDecoder(message).raw(pay)
        return {k: (v.astype(np.int64) if v.dtype.kind in "ui" else v) for k, v in raw.items()}
    full = np.zeros((n, 8), dtype=np.uint8)
    full[:, :L] = pay
    le = full.view("<u8").ravel()
    be = full.view(">u8").ravel() >> np.uint64(8 * (8 - L))
    out = {}
    for s in message.signals:
        if s.byte_order == "little_endian":
            shift, word = s.start, le
        else:
            shift, word = (L - 1 - s.start // 8) * 8 + s.start % 8 - s.length + 1, be
        v = ((word >> np.uint64(shift)) & np.uint64((1 << s.length) - 1)).astype(np.int64)
        if s.is_signed:
            k = np.int64(64 - s.length)
            v = (v << k) >> k
        out[s.name] = v
    return out


def _wd(d, bits):
    """Signed wrap of integer differences to [-2^(bits-1), 2^(bits-1)) (int64 arrays)."""
    half = np.int64(1 << (bits - 1))
    return ((d + half) & np.int64((1 << bits) - 1)) - half


class _Msg:
    """The valid frames (known id, right length, right checksum) of one rule, decoded."""

    def __init__(self, rule, idx, raw):
        self.rule, self.idx, self.raw = rule, idx, raw
        self.names = list(raw)

    def raw_dict(self, j):
        return {k: self.raw[k][j].item() for k in self.names}


def replay_fast(msgs, bridge: OdometryBridge, now: list) -> None:
    """Feed the frames ``msgs`` (a list of can.Message, own output frames removed) to ``bridge``
    (replay mode: no coalescing, clock ``now[0]``), vectorised where the gate allows."""
    n = len(msgs)
    if n == 0:
        return
    ts = np.fromiter((m.timestamp for m in msgs), dtype=float, count=n)
    rules = list(bridge._rules.values())
    index = {k: i for i, k in enumerate(bridge._rules)}
    rid = np.fromiter((-2 if m.is_error_frame else -1 if m.is_remote_frame
                       else index.get((m.arbitration_id, m.is_extended_id), -1) for m in msgs),
                      dtype=np.int64, count=n)
    err_idx = np.flatnonzero(rid == -2)
    busoff = np.zeros(n, dtype=bool)
    if err_idx.size:
        busoff[err_idx] = [bool(msgs[j].arbitration_id & CAN_ERR_BUSOFF) for j in err_idx]
    status = np.zeros(n, dtype=np.int8)  # 0 valid, 1 error frame, 2 unknown, 3 bad length, 4 bad checksum
    status[rid == -2] = 1
    status[rid == -1] = 2
    datas = [m.data for m in msgs]
    lens = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    decoded = []
    for r_i, rule in enumerate(rules):
        idx = np.flatnonzero(rid == r_i)
        L = rule.codec.length
        status[idx[lens[idx] != L]] = 3
        idx = idx[lens[idx] == L]
        sel = operator.itemgetter(*idx.tolist())(datas) if idx.size > 1 else [datas[j] for j in idx]
        pay = np.frombuffer(b"".join(sel), dtype=np.uint8).reshape(idx.size, L)
        ok = np.asarray(rule.codec.check_many(pay), dtype=bool) if idx.size else np.zeros(0, dtype=bool)
        status[idx[~ok]] = 4
        idx, pay = idx[ok], pay[ok]
        decoded.append(_Msg(rule, idx, _decode(rule.codec.message, pay)))
    run = _Run(bridge, rules, decoded, ts, status, busoff)
    run.now = now
    pos = 0
    sequential = 0
    while pos < n:
        if _quiet(bridge):
            pos = run.advance(pos, min(n, pos + CHUNK))
            if pos >= n:
                break
        stop = min(n, pos + SEQUENTIAL_MIN)
        while pos < n and (pos < stop or not _quiet(bridge)):
            msg = msgs[pos]
            now[0] = msg.timestamp
            bridge.check_stale(msg.timestamp)
            bridge.on_message_received(msg)
            pos += 1
            sequential += 1
    bridge.replay_frames = {"vectorised": n - sequential, "sequential": sequential}
    bridge.counters.wrap_ambiguous = getattr(bridge.estimator, "wrap_ambiguous", 0)


def _quiet(bridge) -> bool:
    return bridge._gap_override is None and not any(r.candidates for r in bridge._rules.values())


class _Run:
    """Vectorised evaluation of frames [p, e) from the bridge's state, written back to it."""

    def __init__(self, bridge, rules, decoded, ts, status, busoff):
        self.b, self.rules, self.dec, self.ts, self.status, self.busoff = bridge, rules, decoded, ts, status, busoff
        self.aux_names = [a.name for a in bridge.map.aux]

    def advance(self, p: int, e: int) -> int:
        """Apply frames p.. up to the first one the gate may reject (or e); returns where it stopped."""
        seg = {}
        stop = e
        for d in self.dec:
            lo, hi = np.searchsorted(d.idx, [p, e])
            seg[d.rule.name] = (d, lo, hi)
        clocks = self._unwrap(seg)
        self._cur = {name: (d, lo) for name, (d, lo, hi) in seg.items()}
        own = {}
        for name, (d, lo, hi) in seg.items():
            ev = self._own(d, lo, hi, clocks.get(name))
            own[name] = ev
            if ev["bad"].size:
                stop = min(stop, int(ev["bad"][0]))
        samples, stop = self._group(own, stop)
        stop = self._tick_gate(own, samples, stop)
        self._apply(p, stop, own, samples)
        return stop

    # ---------------------------------------------------------------- per rule, own history
    def _unwrap(self, seg):
        """Sensor times (raw ticks, int64) of each timed rule's frames, per shared clock in log order."""
        out = {}
        by_clock = {}
        for name, (d, lo, hi) in seg.items():
            if d.rule.clock is not None:
                by_clock.setdefault(d.rule.clock, []).append((name, d, lo, hi))
        for clock, members in by_clock.items():
            bits = clock[0]
            idx = np.concatenate([d.idx[lo:hi] for _, d, lo, hi in members])
            raw = np.concatenate([d.raw[d.rule.p.timestamp][lo:hi] for _, d, lo, hi in members])
            order = np.argsort(idx, kind="stable")
            raw_o = raw[order]
            ref = self.b._clocks.get(clock)
            t = np.empty(raw_o.size, dtype=np.int64)
            if raw_o.size:
                if ref is None:
                    first = np.int64(raw_o[0])
                    inc = _wd(np.diff(raw_o), bits)
                    t = np.concatenate([[first], first + np.cumsum(inc)])
                else:
                    inc = _wd(np.diff(np.concatenate([[np.int64(ref[0])], raw_o])), bits)
                    t = np.int64(ref[1]) + np.cumsum(inc)
            back = np.empty_like(t)
            back[order] = t
            pos = 0
            for name, d, lo, hi in members:
                out[name] = back[pos:pos + hi - lo]
                pos += hi - lo
        return out

    def _own(self, d, lo, hi, t):
        """Per frame of one rule: the checks that need only the rule's own previous frame."""
        rule, b = d.rule, self.b
        p = rule.p
        idx = d.idx[lo:hi]
        rx = self.ts[idx]
        nr = idx.size
        timed = bool(p.timestamp)
        if not timed:
            t = rx.copy()
        has_prev = np.ones(nr, dtype=bool)
        prev_t = np.empty(nr, dtype=t.dtype)
        prev_rx = np.empty(nr)
        if nr:
            prev_t[1:], prev_rx[1:] = t[:-1], rx[:-1]
            prev_rx[0] = rule.last_rx if rule.last_rx is not None else np.nan
            if rule.last_t is None:
                has_prev[0] = False
                prev_t[0] = t[0]
            else:
                prev_t[0] = rule.last_t
        bad = np.zeros(nr, dtype=bool)
        k = prev_k = None
        if p.counter:
            k = d.raw[p.counter][lo:hi]
            prev_k = np.empty(nr, dtype=np.int64)
            has_k = np.ones(nr, dtype=bool)
            if nr:
                prev_k[1:] = k[:-1]
                if rule.last_counter is None:
                    has_k[0] = False
                    prev_k[0] = -1
                else:
                    prev_k[0] = rule.last_counter
            same = has_k & (k == prev_k)
            bad |= same & ((t == prev_t) | (not timed))   # duplicate
        else:
            has_k = np.zeros(nr, dtype=bool)
        bad |= has_prev & ~(t > prev_t)                   # late against the rule's own last frame
        step_t = t - prev_t
        dt = step_t * p.timestamp_scale if timed else step_t.astype(float)
        if timed:
            bad |= has_prev & (step_t > rule.max_step)
            if math.isfinite(rule.max_step):
                half = (1 << (p.timestamp_bits - 1)) * p.timestamp_scale
                lim = np.maximum(half, dt + rule.max_step * p.timestamp_scale)
                bad |= has_prev & (rx - prev_rx > lim)
        for i, sig, speed in rule.wheels:
            if speed is not None:
                s = rule.codec.message.get_signal_by_name(sig)
                w = (d.raw[sig][lo:hi] * s.scale + s.offset) * speed + b._w_offset[i]
                bad |= np.abs(w) > b.max_speed[i] + abs(s.scale * speed)
        gap_c = np.zeros(nr, dtype=np.int64)
        stuck = np.zeros(nr, dtype=bool)
        if p.counter:
            if rule.cycle and timed:
                gap_c = np.where(has_k, np.maximum(0, np.rint(dt / rule.cycle).astype(np.int64) - 1), 0)
            else:
                gap_c = np.where(has_k, (k - prev_k - 1) % (1 << p.counter_bits), 0)
            stuck = has_k & (k == prev_k)
        return {"d": d, "lo": lo, "hi": hi, "idx": idx, "rx": rx, "t": t, "dt": dt, "has_prev": has_prev,
                "prev_rx": prev_rx, "bad": idx[bad], "gap_c": gap_c, "stuck": stuck}

    # ---------------------------------------------------------------- samples
    def _group(self, own, stop):
        """Samples completed by the wheel frames before ``stop``: [(t, frame index, {rule: j})].

        Also per wheel frame: the sample time before it (``ts_before``) and the number of samples
        completed before it (``n_before``). Stops at a late wheel frame, an incomplete sample or a
        pending overflow (those go to the sequential code)."""
        b = self.b
        wheel = [own[r.name] for r in b._wheel_rules]
        for ev in wheel:
            m = ev["idx"] < stop
            ev["ts_before"] = np.full(ev["idx"].size, -np.inf)
            ev["n_before"] = np.zeros(ev["idx"].size, dtype=np.int64)
            ev["in"] = int(np.count_nonzero(m))
        t_sample = b._t_sample
        if len(wheel) == 1:
            ev = wheel[0]
            nin = ev["in"]
            t = ev["t"][:nin]
            tb = np.concatenate([[t_sample], t[:-1]]) if nin else np.zeros(0)
            late = np.flatnonzero(~(t > tb))
            if late.size:
                nin = int(late[0])
                stop = min(stop, int(ev["idx"][nin]))
            ev["ts_before"][:nin] = tb[:nin]
            ev["n_before"][:nin] = np.arange(nin)
            name = b._wheel_rules[0].name
            return {"t": t[:nin], "at": ev["idx"][:nin], "groups": {name: np.arange(nin)}, "n": nin}, stop
        # several wheel messages: group by sensor time (each message at most once per time: a
        # second frame of one message at one time is late); a time is complete with all of them
        names = [r.name for r in b._wheel_rules]
        n_w = len(names)
        idx = np.concatenate([ev["idx"][:ev["in"]] for ev in wheel])
        tt = np.concatenate([ev["t"][:ev["in"]] for ev in wheel])
        who = np.concatenate([np.full(ev["in"], w_i) for w_i, ev in enumerate(wheel)])
        loc = np.concatenate([np.arange(ev["in"]) for ev in wheel])
        init = [(tp, nm) for tp, got in b._pending.items() for nm in got]
        it = np.array([tp for tp, _ in init], dtype=tt.dtype)
        iw = np.array([names.index(nm) for _, nm in init], dtype=np.int64)
        all_t = np.concatenate([it, tt])
        all_i = np.concatenate([np.full(it.size, -1), idx])
        all_w = np.concatenate([iw, who])
        all_l = np.concatenate([np.full(it.size, -1), loc])
        u, inv, cnt = np.unique(all_t, return_inverse=True, return_counts=True)
        first = np.full(u.size, np.iinfo(np.int64).max)
        np.minimum.at(first, inv, all_i)
        last = np.full(u.size, -2)
        np.maximum.at(last, inv, all_i)
        done = cnt == n_w
        c_u = np.where(done, last, np.iinfo(np.int64).max)      # completion frame of each time
        order = np.argsort(c_u[done], kind="stable")
        comp_t, comp_i = u[done][order], c_u[done][order]
        # late: a wheel frame no newer than the newest completed time before it
        ts_run = np.maximum.accumulate(np.concatenate([[t_sample], comp_t.astype(float)]))
        nb = np.searchsorted(comp_i, idx, side="left")         # completions before frame idx
        tb = ts_run[nb]
        late = idx[~(tt > tb)]
        stop_late = int(late.min()) if late.size else stop
        bad = [late]
        # incomplete: a newer time completes while an older one waits. Completions before the
        # first late frame come in increasing time order (else the later one's last frame is late)
        nc = int(np.searchsorted(comp_i, stop_late))
        ct, ci = comp_t[:nc], comp_i[:nc]
        if nc:
            q = np.maximum(np.searchsorted(ct, u, side="right"), np.searchsorted(ci, first, side="right"))
            qq = np.minimum(q, nc - 1)
            viol = (q < nc) & (ci[qq] < c_u) & (first < stop_late)
            bad.append(ci[qq][viol])
        # overflow: more than _MAX_PENDING times waiting after a frame
        ev_i = np.concatenate([first[first >= 0], c_u[done]])
        ev_d = np.concatenate([np.ones(np.count_nonzero(first >= 0), dtype=np.int64),
                               -np.ones(np.count_nonzero(done), dtype=np.int64)])
        o = np.lexsort((-ev_d, ev_i))
        open_n = np.count_nonzero(first < 0) + np.cumsum(ev_d[o])
        bad.append(ev_i[o][open_n > _MAX_PENDING])
        bad = np.concatenate(bad)
        if bad.size:
            stop = min(stop, int(bad.min()))
        for w_i, ev in enumerate(wheel):
            sel = who == w_i
            ev["ts_before"][:ev["in"]] = tb[sel]
            ev["n_before"][:ev["in"]] = nb[sel]
        # each completed time's frame of every wheel message (-1: one the bridge held before)
        groups = {}
        slot = np.full((u.size, n_w), -1, dtype=np.int64)
        slot[inv, all_w] = all_l
        cs = np.flatnonzero(done)[order]
        for w_i, nm in enumerate(names):
            groups[nm] = slot[cs, w_i]
        self._init_pending = {tp: dict(got) for tp, got in b._pending.items()}
        return {"t": comp_t, "at": comp_i, "groups": groups, "n": int(comp_t.size)}, stop

    def _tick_gate(self, own, samples, stop):
        """First wheel frame before ``stop`` whose tick increment the gate rejects."""
        b = self.b
        if not b._ticks_gate:
            return stop
        est = b.estimator
        counts_after = self._sample_counts(samples, ticks_only=True)
        for r in b._wheel_rules:
            ev = own[r.name]
            nin = int(np.count_nonzero(ev["idx"] < stop))
            if not nin:
                continue
            tb = ev["ts_before"][:nin]
            check = ev["has_prev"][:nin] & (tb != -np.inf)
            dt = ev["dt"][:nin].astype(float)
            if not r.p.timestamp and r.cycle:
                dt = np.maximum(dt, r.cycle)
            if b._tick is not None:
                with np.errstate(invalid="ignore"):
                    dt = np.maximum(dt, (ev["t"][:nin] - np.where(check, tb, 0)) * b._tick)
            nb = ev["n_before"][:nin]
            d = ev["d"]
            bad = np.zeros(nin, dtype=bool)
            for i, sig, speed in r.wheels:
                if speed is not None:
                    continue
                new = d.raw[sig][ev["lo"]:ev["lo"] + nin]
                directed = b._w_dir[i] is not None   # _tick_step: unsigned pulses since the last reading
                init = np.int64(b._counts[i] if not directed else b._raw_prev[i] or 0)
                col = np.concatenate([[init], counts_after[:, i]]) if counts_after.size else np.array([init])
                prev = col[nb]
                if not directed:
                    dn = _wd(new - prev, est.bits)
                else:
                    dn = (new - prev) % b._cmod
                    if b._raw_prev[i] is None:
                        dn[nb == 0] = 0
                bound = tick_bound(b.max_speed[i], est.cpr, dt) + b.gate.tick_margin
                bad |= check & (np.abs(dn) > bound)
            hit = np.flatnonzero(bad)
            if hit.size:
                stop = min(stop, int(ev["idx"][hit[0]]))
        return stop

    def _group_values(self, samples, name, sig):
        """Raw values of ``sig`` of rule ``name``'s frame in each sample."""
        d, lo = self._seg_of(name)
        g = samples["groups"][name]
        col = d.raw[sig]
        out = col[np.minimum(lo + np.maximum(g, 0), col.size - 1)] if col.size else np.zeros(g.size, dtype=np.int64)
        held = np.flatnonzero(g < 0)
        if held.size:
            out = out.copy()
            for q in held:
                out[q] = self._init_pending[samples["t"][q].item()][name][sig]
        return out

    def _seg_of(self, name):
        return self._cur[name]

    def _sample_counts(self, samples, ticks_only=False):
        """(n_samples, n_wheels) counts after each sample (tick wheels; speed wheels integrated
        unless ``ticks_only``)."""
        b = self.b
        ns = samples["n"]
        out = np.zeros((ns, len(b.map.wheels)), dtype=np.int64)
        if ns == 0:
            return out
        for r in b._wheel_rules:
            for i, sig, speed in r.wheels:
                if speed is None:
                    raw = self._group_values(samples, r.name, sig)
                    out[:, i] = raw if ticks_only or b._w_dir[i] is None else self._pulse_counts(samples, r, i, raw)
                elif not ticks_only:
                    out[:, i] = self._speed_counts(samples, r, i, sig, speed)
        return out

    def _signs(self, samples, r, i):
        """Sign of wheel i at each sample (``OdometryBridge._sign``: the direction signal of the
        wheel's frame, or the one held from another message; a value neither forward nor reverse
        holds the last sign and counts ``direction_unknown``)."""
        b = self.b
        d = b._w_dir[i]
        if d.message == r.name:
            v = self._group_values(samples, r.name, d.signal)
            ok = np.ones(v.size, dtype=bool)
        else:
            v, ok = self._held(("dir", d.message, d.signal), b._dir_hold.get((d.message, d.signal)),
                               samples["at"])
        vals = np.asarray(v[ok].tolist())
        rev = np.isin(vals, list(d.reverse))
        fwd = np.isin(vals, list(d.forward)) if d.forward else np.ones(vals.size, dtype=bool)
        code = np.zeros(v.size, dtype=np.int64)
        code[ok] = np.where(rev, -1, np.where(fwd, 1, 0))
        if d.forward:
            b.counters.direction_unknown += int(np.count_nonzero(~rev & ~fwd))
        pos = np.where(code != 0, np.arange(code.size), -1)
        pos = np.maximum.accumulate(pos)
        sign = np.where(pos >= 0, code[np.maximum(pos, 0)], b._w_sign[i])
        b._w_sign[i] = int(sign[-1])
        return sign

    def _pulse_counts(self, samples, r, i, raw):
        """Direction-signed pulse counts of wheel i after each sample (``_directed_count``: the
        pulses since the last reading, modulo 2^bits, times the sample's sign)."""
        b = self.b
        sign = self._signs(samples, r, i)
        prev = b._raw_prev[i]
        inc = np.empty(raw.size, dtype=np.int64)
        inc[1:] = (raw[1:] - raw[:-1]) % b._cmod
        inc[0] = 0 if prev is None else (int(raw[0]) - int(prev)) % b._cmod
        counts = b._vcount[i] + np.cumsum(sign * inc)
        b._raw_prev[i] = raw[-1].item()
        b._vcount[i] = counts[-1].item()
        return counts

    def _speed_counts(self, samples, r, i, sig, speed):
        b = self.b
        s = r.codec.message.get_signal_by_name(sig)
        w = (self._group_values(samples, r.name, sig) * s.scale + s.offset) * speed + b._w_offset[i]
        if b._w_dir[i] is not None:                  # _sign: this frame's direction or the held one
            w = w * self._signs(samples, r, i)
        t = samples["t"]
        tsec = t * b._tick if b._tick is not None else t.astype(float)
        prev = b._speed.get(i)
        ang = np.empty(t.size)
        if prev is None:
            inc = 0.5 * (w[:-1] + w[1:]) * (tsec[1:] - tsec[:-1])
            ang = np.cumsum(np.concatenate([[0.0], inc]))
        else:
            pw = np.concatenate([[prev[1]], w[:-1]])
            pt = np.concatenate([[prev[0]], tsec[:-1]])
            inc = 0.5 * (pw + w) * (tsec - pt)
            ang = np.cumsum(np.concatenate([[prev[2]], inc]))[1:]
        self._speed_state[i] = (tsec[-1].item(), w[-1].item(), ang[-1].item())
        return np.floor(ang * b.estimator.cpr / (2.0 * math.pi)).astype(np.int64)

    # ---------------------------------------------------------------- write back
    def _apply(self, p, stop, own, samples):
        b, c = self.b, self.b.counters
        self._speed_state = {}
        st = self.status[p:stop]
        c.frames_rx += stop - p
        c.error_frames += int(np.count_nonzero(st == 1))
        c.bus_off += int(np.count_nonzero(self.busoff[p:stop]))
        c.unknown_id += int(np.count_nonzero(st == 2))
        c.bad_length += int(np.count_nonzero(st == 3))
        c.bad_checksum += int(np.count_nonzero(st == 4))
        # samples before stop
        ns = int(np.searchsorted(samples["at"], stop)) if samples["n"] else 0
        samples = self._cut(samples, ns)
        # per rule: accepted frames, counters, stale, last state
        hold_at = {}
        for name, ev in own.items():
            nin = int(np.count_nonzero(ev["idx"] < stop))
            self._stale(ev["d"].rule, ev["idx"][:nin], p, stop)
            if not nin:
                continue
            rule, d, lo = ev["d"].rule, ev["d"], ev["lo"]
            c.accepted += nin
            c.counter_gap += int(ev["gap_c"][:nin].sum())
            c.counter_stuck += int(np.count_nonzero(ev["stuck"][:nin]))
            if rule.p.counter:
                rule.last_counter = int(d.raw[rule.p.counter][lo + nin - 1])
            if nin >= 2:
                rule.before = (ev["t"][nin - 2].item(), d.raw_dict(lo + nin - 2), float(ev["rx"][nin - 2]))
            else:
                rule.before = None if rule.last_t is None or rule.last_rx is None else \
                    (rule.last_t, rule.last_raw, rule.last_rx)
            rule.last_raw = d.raw_dict(lo + nin - 1)
            rule.last_t = ev["t"][nin - 1].item()
            rule.last_rx = float(ev["rx"][nin - 1])
            for sig in rule.dirs:
                hold_at[("dir", rule.name, sig)] = (ev["idx"][:nin], d.raw[sig][lo:lo + nin])
            if rule.gyro is not None:
                g, s = b.map.gyro, rule.codec.message.get_signal_by_name(rule.gyro)
                v = (d.raw[rule.gyro][lo:lo + nin] * s.scale + s.offset) * g.scale + g.offset
                hold_at[("gyro",)] = (ev["idx"][:nin], v)
            for a_name, sig, scale in rule.aux:
                s = rule.codec.message.get_signal_by_name(sig)
                v = (d.raw[sig][lo:lo + nin] * s.scale + s.offset) * scale + b._aux_offset[a_name]
                hold_at[a_name] = (ev["idx"][:nin], v)
        # clocks shared by rules: the newest accepted frame of the clock sets the reference
        newest = {}
        for name, ev in own.items():
            rule = ev["d"].rule
            nin = int(np.count_nonzero(ev["idx"] < stop))
            if nin and rule.clock is not None:
                j = int(ev["idx"][nin - 1])
                if rule.clock not in newest or j > newest[rule.clock][0]:
                    newest[rule.clock] = (j, (int(ev["d"].raw[rule.p.timestamp][ev["lo"] + nin - 1]),
                                              ev["t"][nin - 1].item()))
        for clock, (_, ref) in newest.items():
            b._clocks[clock] = ref
        self._hold_at = hold_at
        if samples["n"]:
            self._samples(samples, hold_at, own)
        for key, (idx, vals) in hold_at.items():   # aux, direction and yaw values held after the run
            if isinstance(key, str):
                b._hold[key] = float(vals[-1])
            elif key[0] == "dir":
                b._dir_hold[key[1:]] = vals[-1].item()
            elif key[0] == "gyro":
                b._yaw = float(vals[-1])
        b._pending = {tp: {nm: (v if w == "init" else self._cur[nm][0].raw_dict(self._cur[nm][1] + v))
                           for nm, (w, v) in got.items()}
                      for tp, got in self._pending_at(samples, own, stop).items()}
        if stop > p:
            b._last_offer = (float(self.ts[stop - 1]), float(self.ts[stop - 1]))

    def _cut(self, samples, ns):
        g = {k: v[:ns] for k, v in samples["groups"].items()}  # arrays of local indices
        return {"t": samples["t"][:ns], "at": samples["at"][:ns], "groups": g, "n": ns}

    def _pending_at(self, samples, own, stop):
        """Wheel frames before ``stop`` not in a completed sample, by sensor time (with the
        bridge's earlier pending ones): {t: {rule: ("init", raw) or ("seg", local index)}}."""
        b = self.b
        if b._n_wheel_msgs == 1:
            return {}
        done_t = samples["t"]
        out = {tp: {nm: ("init", raw) for nm, raw in got.items()}
               for tp, got in b._pending.items() if not np.any(done_t == tp)}
        for r in b._wheel_rules:
            ev = own[r.name]
            nin = int(np.count_nonzero(ev["idx"] < stop))
            t = ev["t"][:nin]
            # completed times increase in log order, and every frame of a time no newer than the
            # last completed one belongs to a completed sample (else the run would have stopped)
            newer = t > done_t[-1] if done_t.size else np.ones(t.size, dtype=bool)
            for k in np.flatnonzero(newer).tolist():   # few: times not yet complete
                out.setdefault(t[k].item(), {})[r.name] = ("seg", k)
        return out

    def _stale(self, rule, acc_idx, p, stop):
        """Stale transitions of ``rule`` over frames [p, stop) (``check_stale`` before each frame):
        between two accepted frames (and after the last) at most one, if any frame's time is more
        than the timeout after the earlier accepted frame's."""
        if stop <= p or not math.isfinite(rule.timeout):
            if acc_idx.size:
                rule.stale = False
            return
        ts = self.ts[p:stop]
        starts = np.concatenate([[p], acc_idx + 1]) - p       # windows tile [p, stop); only the
        L = np.concatenate([[rule.last_rx if rule.last_rx is not None else np.nan], self.ts[acc_idx]])
        mx = np.full(starts.size, -np.inf)                    # last one may be empty
        ne = starts < ts.size
        mx[ne] = np.maximum.reduceat(ts, starts[ne])
        stale0 = np.zeros(starts.size, dtype=bool)
        stale0[0] = rule.stale
        with np.errstate(invalid="ignore"):
            goes = ~np.isnan(L) & ~stale0 & (mx - L > rule.timeout + 1e-6)
        self.b.counters.stale += int(np.count_nonzero(goes))
        rule.stale = bool(goes[-1] or stale0[-1])

    def _per_sample(self, samples, sel, tu, cu, gu, au):
        """Samples through ``OdometryBridge._update`` one by one (estimators without a series
        form), with the yaw rate held at each sample (``_gyro_step``)."""
        b = self.b
        at = samples["at"][sel]
        yaw = self._held(("gyro",), b._yaw, at)[0] if b.map.gyro is not None else None
        rx = self.ts[at].tolist()
        counts = cu.tolist()
        aux = {k: v.tolist() for k, v in au.items()}
        for q in range(sel.size):
            s = Sample(tu[q].item(), tuple(counts[q]), {k: v[q] for k, v in aux.items()}, rx[q],
                       None if math.isnan(gu[q]) else gu[q].item())
            if yaw is not None:
                b._yaw = float(yaw[q])
                s.aux["gyro_rate"] = b._gyro_step()
            self.now[0] = rx[q]
            b._update(s)
        b.counters.wrap_ambiguous = getattr(b.estimator, "wrap_ambiguous", 0)

    def _gyro_rates(self, at):
        """[rad/s] yaw rate over the step to each sample completed at frames ``at``
        (``OdometryBridge._gyro_step``: the mean of the rates held at the step's two ends)."""
        b = self.b
        yaw = self._held(("gyro",), b._yaw, at)[0].astype(float)
        prev = np.concatenate([[yaw[0] if b._yaw_sample is None else b._yaw_sample], yaw[:-1]])
        rate = 0.5 * (prev + yaw)
        if b._yaw_sample is None:
            rate[0] = yaw[0]
        b._yaw = b._yaw_sample = float(yaw[-1])
        return rate

    def _held(self, key, init, at):
        """(values, ok) of a held signal at the frames ``at``: the newest accepted value at or
        before each, else ``init`` (None: not held yet)."""
        v = np.zeros(at.size, dtype=object)
        ok = np.zeros(at.size, dtype=bool)
        if init is not None:
            v[:] = init
            ok[:] = True
        if key in self._hold_at:
            idx, vals = self._hold_at[key]
            q = np.searchsorted(idx, at, side="right") - 1
            got = q >= 0
            v[got] = vals[q[got]].tolist() if got.any() else []
            ok |= got
        return v, ok

    def _samples(self, samples, hold_at, own):
        """Hold, gap, update and output of the completed samples."""
        b, c = self.b, self.b.counters
        ns = samples["n"]
        at = samples["at"]
        t_raw = samples["t"]
        counts = self._sample_counts(samples)
        # aux held at each sample's completing frame
        aux = {}
        have = np.ones(ns, dtype=bool)
        for name in self.aux_names:
            v = np.full(ns, np.nan)
            okn = np.zeros(ns, dtype=bool)
            if name in b._hold:
                v[:] = b._hold[name]
                okn[:] = True
            if name in hold_at:
                idx, vals = hold_at[name]
                q = np.searchsorted(idx, at, side="right") - 1
                got = q >= 0
                v[got] = vals[q[got]]
                okn |= got
            aux[name] = v
            have &= okn
        if b._need is not None:                      # _held_all: direction signals and the gyro
            for key in b._need:
                have &= self._held(("dir",) + tuple(key), b._dir_hold.get(key), at)[1]
            if b.map.gyro is not None:
                have &= self._held(("gyro",), b._yaw, at)[1]
        # the sample times [s] and gaps (as _sample)
        tick = b._tick
        tsec = t_raw * tick if tick is not None else t_raw.astype(float)
        t0 = b._t_sample
        prev = np.concatenate([[t0 * tick if (tick is not None and t0 != -math.inf) else t0], tsec[:-1]])
        with np.errstate(invalid="ignore"):
            gap = np.where(prev == -np.inf, np.nan, tsec - prev)
        gap_rx = np.full(ns, np.nan)
        for r in b._wheel_rules:
            ev = own[r.name]
            pos = np.searchsorted(ev["idx"], at)
            mine = (pos < ev["idx"].size) & (ev["idx"][np.minimum(pos, ev["idx"].size - 1)] == at)
            if np.any(mine):
                k = pos[mine]
                gap_rx[mine] = ev["rx"][k] - ev["prev_rx"][k]
        use = ~np.isnan(gap_rx) & (gap_rx > 0)
        gap = np.where(use, np.where(np.isnan(gap), gap_rx, np.maximum(gap, gap_rx)), gap)
        # state after the samples
        b._t_sample = t_raw[-1].item()
        last_counts = counts[-1].tolist()
        for i in range(len(b._counts)):
            b._counts[i] = last_counts[i]
        b._speed.update(self._speed_state)
        c.waiting_aux += int(np.count_nonzero(~have))
        sel = np.flatnonzero(have)
        if not sel.size:
            return
        c.samples += sel.size
        tu = tsec[sel]
        cu = counts[sel]
        gu = gap[sel]
        au = {k: v[sel] for k, v in aux.items()}
        prev_u = np.concatenate([[np.nan if b._t_update is None else b._t_update], tu[:-1]])
        with np.errstate(invalid="ignore"):
            dt = tu - prev_u
        dt = np.where(dt > 0, dt, np.nan)
        est = b.estimator
        gyro = not isinstance(est, EncoderOdometry)
        if gyro:                                     # the fused EKF: GyroOdometry.run over the samples
            if b._t_update is None and b.start is None and est.pose is not None \
                    or np.any(np.isnan(dt[1 if b._t_update is None else 0:])):
                self._per_sample(samples, sel, tu, cu, gu, au)   # a sample without a time step
                return
            au = {**au, "gyro_rate": self._gyro_rates(samples["at"][sel])}
        poses = np.zeros((sel.size, 3))
        dist = np.zeros((sel.size, len(b._counts)))
        vv = np.full(sel.size, np.nan)
        ww = np.full(sel.size, np.nan)
        i0 = 0
        if b._t_update is None and b.start is not None:
            poses[0] = est.reset(cu[0], b.start)
            i0 = 1
        if sel.size > i0:
            latched = est._last is not None
            poses[i0:], _ = est.run(cu[i0:], dt=dt[i0:], gap=gu[i0:], **{k: v[i0:] for k, v in au.items()})
            st = est.steps
            off = i0 + (0 if latched else 1)
            if not latched:
                dist[i0] = 0.0
            tc = st["total_counts"]
            if tc.size:
                dist[off:] = est.r * (2.0 * math.pi) * tc / est.cpr
            with np.errstate(invalid="ignore"):
                vv[off:] = st["dx"] / dt[off:]
                ww[off:] = st["omega"] if gyro else st["dphi"] / dt[off:]
        b._t_update = tu[-1].item()
        c.updates += sel.size
        c.wrap_ambiguous = getattr(est, "wrap_ambiguous", 0)
        b.latencies.extend([0.0] * sel.size)
        if b.poses is not None:
            b.poses.extend(zip(tu.tolist(), poses[:, 0].tolist(), poses[:, 1].tolist(), poses[:, 2].tolist()))
        if b._csv_file is not None:
            nod = np.isnan(dt)
            rows = []
            for q, (tq, x, y, ph, v, w, dq) in enumerate(zip(tu.tolist(), poses[:, 0].tolist(),
                                                          poses[:, 1].tolist(), poses[:, 2].tolist(),
                                                          vv.tolist(), ww.tolist(), dist.tolist())):
                vs = "" if nod[q] else repr(v)
                wsr = "" if nod[q] else repr(w)
                rows.append(",".join([repr(tq), repr(x), repr(y), repr(ph), vs, wsr, *map(repr, dq)]))
            b._csv_file.write("\r\n".join(rows) + "\r\n")


def replay_file(log, bmap: BridgeMap, *, csv_path=None, keep_poses: bool = False, limit: int | None = None,
                start=None) -> OdometryBridge:
    """``replay.replay`` through the fast path (the caller checked ``supports``)."""
    from .replay import LogDamage, read_log
    log = Path(log)
    own = {(bmap.message(m).frame_id, bmap.message(m).is_extended_frame) for m in bmap.output.values()}
    now = [0.0]
    bridge = OdometryBridge(bmap, csv_path=csv_path, keep_poses=keep_poses, clock=lambda: now[0], start=start)
    damage = bridge.log_damage = LogDamage()
    bridge.replay_frames = {"vectorised": 0, "sequential": 0}

    def counted(_n):
        bridge.counters.bad_log_lines += 1

    try:
        frames = read_log(log, damage, counted)
        if own:
            ids = {i for i, _ in own}
            frames = (m for m in frames if m.arbitration_id not in ids or (m.arbitration_id, m.is_extended_id) not in own)
        msgs = list(frames if limit is None else itertools.islice(frames, max(1, limit)))  # as the per-frame loop
        replay_fast(msgs, bridge, now)
    finally:
        bridge.stop()
    return bridge
