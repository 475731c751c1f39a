/* FMI 3 Binary and Clock variables and Event Mode in Co-Simulation for the FMI-LS-BUS FMUs
 * (N_BIN > 0 in model_vars.h). Included once by fmi3_layer.c after layer_core.h.
 *
 * Binary values live in ModelState (bin[], bin_len[]), so FMU state get/set/serialise keeps them.
 * Rx_Data (input) is copied in by fmi3SetBinary; Tx_Data (output) is handed out by fmi3GetBinary
 * as a pointer into the instance, valid until the next call that changes it.
 * In Event Mode the model evaluates lazily (model_ls_event) before any getter once an input or a
 * clock was set; fmi3UpdateDiscreteStates evaluates, lets the model schedule (model_ls_end_event),
 * then empties every Binary whose clock was active and deactivates every clock. */
#ifndef WMR_LSBUS_LAYER_H
#define WMR_LSBUS_LAYER_H

static int ls_find(const unsigned int *vrs, int n, unsigned int vr) { return core_find(vrs, n, vr); }

/* run the model's event evaluation if something was set since; Error (logged) on a malformed operation */
static WmrStatus ls_evaluate(Instance *inst) {
    if (inst->state != MODE_EVENT || !inst->s.ls_dirty) return WMR_OK;
    inst->s.ls_dirty = 0;
    if (model_ls_event(inst) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    return WMR_OK;
}

static void ls_touch(Instance *inst) { inst->s.ls_dirty = 1; }

/* A node's countdown Tx_Clock (can_terminal(tx="countdown", tx_interval=P): IVAR 'd', PERIOD_CLK = P > 0) is
 * scheduled here, not by the model: clk_interval holds the time of its next tick [s] (the start + P, then
 * every P); at every event its interval is the time left, announced as fmi3IntervalChanged (FMI-LS-BUS 1.0.0:
 * a countdown interval may change in any Event Mode), so an importer needs no previous interval. */
static int ls_node_countdown(int k) { return IVAR_CLK[k] == 'd' && PERIOD_CLK[k] > 0.0; }

static void ls_schedule_countdown(Instance *inst) {
    int k;
    double now = inst->s.time, tol = 1e-9 * (1.0 + fabs(now));
    for (k = 0; k < N_CLK; k++) {
        if (!ls_node_countdown(k)) continue;
        if (!inst->s.clk[k] && inst->s.clk_qualifier[k] == fmi3IntervalNotYetKnown)
            inst->s.clk_interval[k] = now + PERIOD_CLK[k]; /* the first event: first tick one period later */
        else if (inst->s.clk[k])
            while (inst->s.clk_interval[k] <= now + tol) inst->s.clk_interval[k] += PERIOD_CLK[k];
        inst->s.clk_qualifier[k] = fmi3IntervalChanged;
    }
}

static WmrStatus ls_get_binary(Instance *inst, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                               fmi3Binary values[], size_t nValues) {
    size_t j;
    if (nValues != nvr) {
        core_log(inst, WMR_ERROR, "logStatusError", "fmi3GetBinary: nValues must equal nValueReferences");
        return WMR_ERROR;
    }
    if (ls_evaluate(inst) != WMR_OK) return WMR_ERROR;
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_BIN, N_BIN, vr[j]);
        if (k < 0) {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3GetBinary: no Binary variable with value reference %u", vr[j]);
            return WMR_ERROR;
        }
        sizes[j] = inst->s.bin_len[k];
        values[j] = inst->s.bin[k];
    }
    return WMR_OK;
}

static WmrStatus ls_set_binary(Instance *inst, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                               const fmi3Binary values[], size_t nValues) {
    size_t j;
    if (nValues != nvr) {
        core_log(inst, WMR_ERROR, "logStatusError", "fmi3SetBinary: nValues must equal nValueReferences");
        return WMR_ERROR;
    }
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_BIN, N_BIN, vr[j]);
        if (k < 0 || KIND_BIN[k] != 'i') {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3SetBinary: no Binary input with value reference %u", vr[j]);
            return WMR_ERROR;
        }
        if (sizes[j] > MAX_BIN[k] || (sizes[j] > 0 && !values[j])) {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3SetBinary: %s takes at most %u bytes (maxSize), got %lu",
                     NAME_BIN[k], MAX_BIN[k], (unsigned long)sizes[j]);
            return WMR_ERROR;
        }
        if (sizes[j] > 0) memcpy(inst->s.bin[k], values[j], sizes[j]);
        inst->s.bin_len[k] = (uint32_t)sizes[j];
    }
    ls_touch(inst);
    return WMR_OK;
}

static WmrStatus ls_get_clock(Instance *inst, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    size_t j;
    if (ls_evaluate(inst) != WMR_OK) return WMR_ERROR;
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_CLK, N_CLK, vr[j]);
        if (k < 0) {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3GetClock: no Clock with value reference %u", vr[j]);
            return WMR_ERROR;
        }
        values[j] = inst->s.clk[k] ? fmi3ClockActive : fmi3ClockInactive;
    }
    return WMR_OK;
}

static WmrStatus ls_set_clock(Instance *inst, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    size_t j;
    if (inst->state != MODE_EVENT) {
        core_log(inst, WMR_ERROR, "logStatusError", "fmi3SetClock: only allowed in Event Mode");
        return WMR_ERROR;
    }
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_CLK, N_CLK, vr[j]);
        if (k < 0 || KIND_CLK[k] != 'i') {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3SetClock: no input Clock with value reference %u", vr[j]);
            return WMR_ERROR;
        }
        if (values[j] && !inst->s.clk[k]) {
            inst->s.clk_done[k] = 0;
            if (IVAR_CLK[k] == 'd') inst->s.clk_qualifier[k] = fmi3IntervalNotYetKnown; /* this countdown elapsed */
        }
        inst->s.clk[k] = values[j] ? 1 : 0;
    }
    ls_touch(inst);
    return WMR_OK;
}

static WmrStatus ls_get_interval(Instance *inst, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                 fmi3IntervalQualifier qualifiers[]) {
    size_t j;
    if (ls_evaluate(inst) != WMR_OK) return WMR_ERROR;
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_CLK, N_CLK, vr[j]);
        if (k < 0 || IVAR_CLK[k] == 'g') {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3GetIntervalDecimal: no time-based Clock with value "
                     "reference %u", vr[j]);
            return WMR_ERROR;
        }
        if (ls_node_countdown(k)) {
            double left = inst->s.clk_interval[k] - inst->s.time;
            intervals[j] = inst->s.clk_qualifier[k] == fmi3IntervalNotYetKnown ? 0.0 : left > 0.0 ? left : 0.0;
            qualifiers[j] = (fmi3IntervalQualifier)inst->s.clk_qualifier[k];
        } else if (IVAR_CLK[k] == 'd') {
            intervals[j] = inst->s.clk_interval[k];
            qualifiers[j] = (fmi3IntervalQualifier)inst->s.clk_qualifier[k];
            if (inst->s.clk_qualifier[k] == fmi3IntervalChanged) inst->s.clk_qualifier[k] = fmi3IntervalUnchanged;
        } else {
            intervals[j] = PERIOD_CLK[k];
            qualifiers[j] = fmi3IntervalUnchanged;
        }
    }
    return WMR_OK;
}

/* the same as fractions of a nanosecond resolution (counter / 10^9 s) */
static WmrStatus ls_get_interval_fraction(Instance *inst, const fmi3ValueReference vr[], size_t nvr,
                                          fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                          fmi3IntervalQualifier qualifiers[]) {
    size_t j;
    for (j = 0; j < nvr; j++) {
        fmi3Float64 iv;
        if (ls_get_interval(inst, &vr[j], 1, &iv, &qualifiers[j]) != WMR_OK) return WMR_ERROR;
        resolutions[j] = 1000000000u;
        counters[j] = iv > 0.0 && iv < 1.8e10 ? (fmi3UInt64)(iv * 1e9 + 0.5) : 0u;
    }
    return WMR_OK;
}

static WmrStatus ls_get_shift(Instance *inst, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    size_t j;
    for (j = 0; j < nvr; j++) {
        int k = ls_find(VR_CLK, N_CLK, vr[j]);
        if (k < 0 || IVAR_CLK[k] == 'g' || IVAR_CLK[k] == 'd') {
            core_log(inst, WMR_ERROR, "logStatusError", "fmi3GetShiftDecimal: no periodic Clock with value reference %u",
                     vr[j]);
            return WMR_ERROR;
        }
        shifts[j] = SHIFT_CLK[k];
    }
    return WMR_OK;
}

/* fmi3UpdateDiscreteStates of an LS-BUS FMU */
static WmrStatus ls_update(Instance *inst, int *next_defined, double *next_time) {
    int k;
    *next_defined = 0;
    *next_time = 0.0;
    inst->s.ls_dirty = 1;
    if (ls_evaluate(inst) != WMR_OK) return WMR_ERROR;
    if (model_ls_end_event(inst, next_time, next_defined) != WMR_OK) {
        core_log(inst, WMR_ERROR, "logStatusError", "%s", inst->message);
        return WMR_ERROR;
    }
    ls_schedule_countdown(inst);
    for (k = 0; k < N_BIN; k++)
        if (inst->s.clk[CLK_OF_BIN[k]]) inst->s.bin_len[k] = 0;
    for (k = 0; k < N_CLK; k++) inst->s.clk[k] = 0;
    return WMR_OK;
}

#endif
