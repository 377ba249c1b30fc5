"""Forward selection over the effect catalogue, as many findings as are significant.

Each round fits every (effect, location) hypothesis on the train part of the residual and ranks
them by the weighted held-out residual they remove. The best is judged by the significance gate
(`significance.judge`); when it fails, the next ones are tried (another effect, another joint)
before the search concludes that nothing more is there. An accepted effect is subtracted, the
selected effects are refitted together (backfitting), the noise floor and the weights are
re-estimated from what is left, and the search repeats. Where the model has dry friction of
its own, "subtracted" means taken from the torque before that friction holds a stuck joint
(`joint_torque.rest`).

Four refinements keep close calls honest:
  simpler     backlash with a compliant contact contains elasticity, and a payload (7
              parameters) takes up a link's mass error (1); each is kept only when it adds
              held-out gain over the simpler effect that generalises
  competing   another effect that passes the gate on the same residual and joints, removing at
              least `COMPETE` of the winner's gain, is reported beside the finding with its own
              numbers: the log cannot tell the two apart
  pairs       before the search concludes that nothing more is there, the best candidates it
              turned down are fitted in pairs with those acting on their joint: two effects
              at one joint, each sized wrong while the other is missing, can both fail alone
              and both pass together (`_pair`)
  locations   once everything is found, a finding of a joint- or link-located effect moves
              to another location of its effect that leaves less of the held-out residual
              with all refitted beside it (`_relocate`)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from .effects.base import Candidate, Fit, weighted_sse
from .effects.joint_torque import holds, rest
from .effects.sensor import TAKE_UP_RANGE, exact_prediction, shift_regressor
from .significance import Gate, Verdict, generalisation, judge, noise_floor

log = logging.getLogger(__name__)

TRIES = 8          # best candidates judged per round (then each other joint's best) before
#                    concluding that none is significant
COMPETE = 0.6      # a rival removing this share of the winner's held-out gain competes with it
RIVAL_LEFT = 1.5   # ... unless it leaves more than this many times the winner's remainder
NESTED_GAIN = 0.1  # share of elasticity's held-out remainder that backlash must remove as well
# the backlash forms with a compliant contact, which contain elasticity at their joint
NESTING_FORMS = ("torque", "load")
PAYLOAD_RATIO = 2.0  # a last link this many times its modelled mass is carrying a payload
REFIT_TOP = 4      # candidates re-ranked per round with the findings so far refitted beside them
PAIR_FAILED = 3    # at a search's end, the best turned-down candidates tried in pairs (`_pair`)
PAIR_PARTNERS = 3  # ... each with this many partners acting on its joint
# once everything is found, a finding of these effects moves to another location of its
# effect that leaves RELOCATE_GAIN less of the held-out residual (`_relocate`); the
# reading-side effects are placed by their own link-side steps, and their fits cost more
RELOCATABLE = ("link_mass_error", "joint_friction", "armature", "torque_saturation")
RELOCATE_GAIN = 0.05
RELOCATE_TRIES = 6    # ... of the other locations, this many tried, the best alone first
LEFTOVER = 0.005   # a finding must be this large beside what the others explain on its joints
# ... and this large on joints the model's own dry friction holds: what the others leave there
# carries the imperfection of that friction's law as well (likely its smoothed stick-slip
# against the engine's constraint; not shown); on the xArm6, leftovers of 1.1-2.2% passed as a
# 0.005 N·m friction or a 0.22 rad encoder offset beside a single link mass or payload. A true
# second effect beside the frictions of every joint is estimated (not measured) at 5% or more
LEFTOVER_HELD = 0.03


@dataclass
class Selected:
    """An accepted finding: the candidate, its (back)fitted state, and its test results."""

    cand: Candidate
    fit: Fit
    verdict: Verdict
    gain_share: float
    rivals: list = field(default_factory=list)   # (Candidate, Fit, Verdict, gain ratio)
    runner_up: tuple | None = None               # (label, share) of the best other effect


@dataclass
class Outcome:
    selected: list
    residual: np.ndarray
    floor: np.ndarray
    rejected: list        # (label, reasons) of candidates judged and turned down
    # (Candidate, Fit, Verdict) of those the search's last round judged and turned down
    turned_down: list = field(default_factory=list)


def _weights(floor: np.ndarray) -> np.ndarray:
    return 1.0 / floor ** 2


def _refitted_beside(selected) -> dict:
    """Per fitted joint, the regressors of the findings so far that are linear at their state
    (the frictions'), refitted beside each candidate while it is scored."""
    out = {}
    for s in selected:
        for j, cols in (s.fit.columns or {}).items():
            out[j] = np.column_stack([out[j], cols]) if j in out else cols
    return out


def _score(cands, r, ctx, warm, skip, progress, label, selected=()):
    """Every candidate fitted on the residual `r`, ranked by the weighted held-out residual it
    removes. Linear effects are scored net of the frictions found so far, refitted beside
    them (`Context.partial_out`): a friction fitted first has taken up the constant part of a
    gravity-shaped effect, so on `r` alone that effect would look too small to rank."""
    base = weighted_sse(r, ctx.weights, ~ctx.train)
    scored = []
    items = progress(cands, label) if progress else cands
    ctx.partial = _refitted_beside(selected) or None
    try:
        for cand in items:
            if cand.label in skip:
                continue
            fit = cand.fit(r, ctx, warm.get(cand.label))
            if fit is None:
                continue
            if fit.state:
                warm[cand.label] = fit.state
            scored.append((base - weighted_sse(r - fit.pred, ctx.weights, ~ctx.train), cand,
                           fit))
    finally:
        ctx.partial = None
    scored.sort(key=lambda s: -s[0])
    return scored, base


def _simpler(cand, fit, by_label, scored):
    """The simpler effect a candidate must do better than, or None: elasticity alone at the
    same joint for backlash with a compliant contact (which contains it), and the best link
    mass for a payload (a point mass with a free COM and inertia, 7 parameters, also takes up
    one link's mass error, 1 parameter, on the joints below it)."""
    if cand.nests and fit.params.get("form") in NESTING_FORMS:
        return by_label.get(f"{cand.nests}@{cand.joint}")
    if cand.effect == "payload_mass":
        return next((c for _, c, _ in scored if c.effect == "link_mass_error"), None)
    return None


def _prefer_simpler(cand, fit, verdict, r, ctx, gate, other):
    """Keep the simpler explanation `other` unless the candidate removes at least NESTED_GAIN
    of what it leaves on the tail of the joints the candidate touches, and that extra gain
    generalises. Measured on those joints alone: over every joint, the noise of the others
    makes any remainder look small (a play removing 73% of what elasticity left on its joint
    removed 7% of the weighted remainder of all six). A play with a slow take-up
    (`_slow_take_up`) never displaces the simpler explanation."""
    simple = other.fit(r, ctx)
    if simple is None:
        return cand, fit, verdict
    if _payload_at_the_flange(cand, other, simple, ctx):
        return cand, fit, verdict
    w = ctx.weights * verdict.affected
    rest = r - simple.pred
    left = weighted_sse(rest, w, ~ctx.train)
    extra = (left - weighted_sse(r - fit.pred, w, ~ctx.train)) / (left + 1e-300)
    diff = fit.pred - simple.pred
    if extra >= NESTED_GAIN and not _slow_take_up(fit) and \
            generalisation(rest, diff, w, ctx.train) >= gate.min_consistency:
        return cand, fit, verdict
    v = judge(r, simple, ctx, gate)
    return (other, simple, v) if v.passed else (cand, fit, verdict)


def _slow_take_up(fit) -> bool:
    """Whether a play is taken up over the longest duration searched. A gear crosses its play
    in milliseconds to tens of them; a fit that wants more smoothing than the search allows
    has its switch standing in for a slower process, and beside the elasticity it contains
    that is the elastic joint's own wind-up against the link's friction (an xArm6 base joint
    behind a 500 N·m/rad spring was fitted as a play with an 80 ms take-up that did 10% better
    than the elasticity on its joint). Such a play does not displace that elasticity."""
    return fit.params.get("take_up_time", 0.0) >= 0.99 * TAKE_UP_RANGE[1]


def _prefer_nesting(cand, fit, verdict, r, ctx, gate, cands):
    """The effect that contains an accepted one at its joint (backlash with a compliant contact
    contains elasticity), kept instead when it passes and does better by the same test as
    `_prefer_simpler`. The ranking alone cannot decide between them: it weights the joint by a
    floor inflated by the very effect both explain, so the other joints' noise decides (a play
    taken up over a torque band, which left 21% less than elasticity on its joint, ranked 2%
    below it)."""
    richer = next((c for c in cands if c.nests == cand.effect and c.joint == cand.joint), None)
    if richer is None:
        return cand, fit, verdict
    other = richer.fit(r, ctx)
    if other is None or other.params.get("form") not in NESTING_FORMS:
        return cand, fit, verdict
    v = judge(r, other, ctx, gate)
    if not v.passed:
        return cand, fit, verdict
    kept = _prefer_simpler(richer, other.alone(), v, r, ctx, gate, cand)
    return kept if kept[0] is richer else (cand, fit, verdict)


def _contained(selected, cands, ctx) -> set:
    """Labels of the candidates that a finding contains, which are not searched beside it: a
    payload (a point mass with a free position and inertia at the last link) contains that
    link's mass error (its modelled body scaled). Beside the payload, the link's mass error
    only takes up what the payload's fit left of its own signature (on the iiwa, a second
    finding at link 7 that removed 47% of a payload's leftover)."""
    if not any(s.cand.effect == "payload_mass" for s in selected):
        return set()
    return {c.label for c in cands if c.effect == "link_mass_error" and c.link == ctx.last_link}


def _flange_load(cand, fit, r, ctx, gate, cands):
    """The payload (candidate, fit, verdict) in place of a last link's mass error that
    multiplies the link's modelled mass by more than PAYLOAD_RATIO, if that payload passes;
    else None. The converse of `_payload_at_the_flange`, for when the link's mass ranks above
    the payload (a 1.5 kg payload on the xArm6 was reported as link6 x12, its COM offset left
    to an encoder offset and a second link mass)."""
    if cand.effect != "link_mass_error" or cand.link != ctx.last_link or \
            float(fit.params.get("ratio", 1.0)) <= PAYLOAD_RATIO:
        return None
    payload = next((c for c in cands if c.effect == "payload_mass"), None)
    other = payload.fit(r, ctx) if payload is not None else None
    if other is None:
        return None
    v = judge(r, other, ctx, gate)
    return (payload, other.alone(), v) if v.passed else None


def _payload_at_the_flange(cand, other, simple, ctx) -> bool:
    """A payload is kept over the last link's mass error when that error would more than
    multiply the link's modelled mass by PAYLOAD_RATIO. A link mass error is a model's error
    in a link it describes (tens of percent); a last link several times heavier than modelled
    is a load at the flange, and the payload, whose fit contains that link mass with its
    position and inertia free, is what it is (a 1.6 kg payload on the xArm6 was reported as
    link6 x15.7)."""
    return (cand.effect == "payload_mass" and other.effect == "link_mass_error"
            and other.link == ctx.last_link
            and float(simple.params.get("ratio", 1.0)) > PAYLOAD_RATIO)


def _rivals(winner, gain, scored, r, ctx, gate, selected_labels):
    """Other effects that explain the winner's residual about as well (they remove at least
    COMPETE of its gain and leave at most RIVAL_LEFT times what it leaves) and pass the gate."""
    out = []
    aff = winner[2].affected
    test = ~ctx.train
    left = weighted_sse(r - winner[1].pred, ctx.weights, test)
    for g, cand, fit in scored:
        if g < COMPETE * gain or cand.effect == winner[0].effect:
            continue
        if weighted_sse(r - fit.pred, ctx.weights, test) > RIVAL_LEFT * left:
            continue
        nested = (cand.nests == winner[0].effect or winner[0].nests == cand.effect) and \
            cand.joint == winner[0].joint
        if nested:  # the same explanation with or without a play, not a rival
            continue
        if cand.label in selected_labels:
            continue
        v = judge(r, fit, ctx, gate)
        if v.passed and (v.affected & aff).any():
            out.append((cand, fit, v, g / gain))
        if len(out) >= 2:
            break
    return out


def _leftover(fit, verdict, explained, ctx) -> str | None:
    """Why a candidate is too small beside what the findings so far explain on its joints
    (LEFTOVER of it), or None. Each effect model is right to a fraction of a percent of its
    signature (numerical derivatives, first-order expansions, a payload's shape); below that,
    a second effect on the same joints cannot be told from the first one's imperfection."""
    aff = verdict.affected
    if not aff.any():
        return None
    test = ~ctx.train
    size = np.sqrt(np.mean(fit.pred[test][:, aff] ** 2))
    before = np.sqrt(np.mean(explained[test][:, aff] ** 2))
    held = holds(ctx) and bool(np.any(ctx.own.coulomb[aff] > 0))
    share = LEFTOVER_HELD if held else LEFTOVER
    if size < share * before:
        return (f"{size:.2g} N·m, under {share:.1%} of the {before:.3g} N·m the findings "
                "so far explain on its joints" + (", which the model's own dry friction holds"
                                                  if held else ""))
    return None


def _judged(here, fit, r0, ctx, gate) -> Verdict:
    """The gate's verdict on a fit to the residual `here`, failed as well when the fit is too
    small beside what the findings so far explain on its joints (`_leftover`)."""
    verdict = judge(here, fit, ctx, gate)
    small = _leftover(fit, verdict, r0 - here, ctx)
    if small:
        verdict.passed = False
        verdict.reasons.append(small)
    return verdict


def backfit(selected, r0, ctx, sweeps: int = 2, full: bool = False):
    """Refit each selected effect on the residual left by the others (coordinate descent), so
    that an effect found early does not keep absorbing the signature of one found later.
    Nonlinear parameters stay where they were unless `full` (a search from scratch)."""
    for _ in range(sweeps):
        for s in selected:
            warm = None if full else (s.fit.state or None)
            refit = s.cand.fit(_without(s, selected, r0, ctx), ctx, warm)
            if refit is not None:
                s.fit = refit
    return rest(ctx, r0, (s.fit for s in selected))


def _without(s, selected, r0, ctx):
    """The residual that `s` (one of `selected`) is refitted or judged on: what all of them
    leave, plus its own prediction. Where the model's dry friction holds a joint, this is not
    the residual of the others alone (`joint_torque.rest`): the friction holds what is left
    with `s` modelled too, so `s` is fitted at that friction's state, as in a coordinate
    descent in which the friction is one more term. Without such a friction, it is the
    residual of the others."""
    if not holds(ctx):
        return rest(ctx, r0, (o.fit for o in selected if o is not s))
    return rest(ctx, r0, (o.fit for o in selected)) + s.fit.pred


class _Trial:
    """A selected effect's fit while a candidate is tried beside it."""

    def __init__(self, cand, fit):
        self.cand, self.fit = cand, fit


def _rerank(scored, selected, r0, r, ctx, base):
    """The REFIT_TOP best candidates ranked again by what they remove once the effects found
    so far are refitted beside them: an effect found early absorbs part of a later one's
    signature (a payload fitted before an encoder offset takes some of its gravity torque),
    so a candidate's gain on the current residual alone undersells the right one."""
    if not selected:
        return [(g, c, f, None) for g, c, f in scored]
    out = []
    for gain, cand, fit in scored[:REFIT_TOP]:
        if gain <= 0:
            break
        # started from the candidate's own prediction at its joint fit with the frictions,
        # so that one sweep moves the frictions off what the candidate explains
        trial = [_Trial(s.cand, s.fit) for s in selected] + [_Trial(cand, fit.alone())]
        rest = backfit(trial, r0, ctx, sweeps=1)
        out.append((base - weighted_sse(rest, ctx.weights, ~ctx.train), cand, trial[-1].fit,
                    trial))
    out.sort(key=lambda x: -x[0])
    return out + [(g, c, f, None) for g, c, f in scored[len(out):]]


def _tried(ranked):
    """The candidates judged in a round: the TRIES best, then the best of each joint that has
    none among them. A joint whose floor is inflated by the effect it carries (a play's
    take-up the nuisance model cannot follow) weighs little in every candidate's gain, so its
    own candidates may rank below TRIES others and never be judged; the gate judges them with
    the floor left after them."""
    head = ranked[:TRIES]
    seen = {c.joint for _, c, _, _ in head}
    out = list(head)
    for item in ranked[TRIES:]:
        joint = item[1].joint
        if joint is not None and joint not in seen and item[0] > 0:
            seen.add(joint)
            out.append(item)
    return out


def run(cands, r0, ctx, gate: Gate, max_rounds: int, progress=None) -> Outcome:
    """The search; `ctx.weights` is updated in place from the floor at every round."""
    by_label = {c.label: c for c in cands}
    r, selected, rejected, warm, turned_down = r0.copy(), [], [], {}, []
    floor = noise_floor(r, ctx)
    round_, redo = 0, 0
    while round_ < max_rounds:
        ctx.weights = _weights(floor)
        skip = {s.cand.label for s in selected} | _contained(selected, cands, ctx)
        label = f"round {round_ + 1}" + (f", ranked again with a lower floor ({redo})"
                                         if redo else "")
        scored, base = _score(cands, r, ctx, warm, skip, progress, label, selected)
        accepted, lower, failed = None, floor, []
        for gain, cand, fit, trial in _tried(_rerank(scored, selected, r0, r, ctx, base)):
            if gain <= 0:
                continue
            here = r
            if trial is not None:  # judged on what is left once the others are refitted
                here = _without(trial[-1], trial, r0, ctx)
            elif round_ > 0 and fit.state:  # a full search, not the warm start, before judging
                full = cand.fit(r, ctx)
                if full is not None:
                    fit = full
                    gain = base - weighted_sse(r - fit.pred, ctx.weights, ~ctx.train)
            verdict = _judged(here, fit, r0, ctx, gate)
            lower = np.minimum(lower, verdict.floor)
            log.info("round %d: %s share %.3f reduction %.2f snr %.1f t %.1f%s", round_ + 1,
                     cand.label, verdict.share, verdict.reduction, verdict.snr,
                     verdict.consistency, "" if verdict.passed else " rejected")
            if not verdict.passed:
                rejected.append((cand.label, verdict.reasons))
                failed.append((cand, fit, verdict))
                continue
            simpler = _simpler(cand, fit, by_label, scored)
            load = _flange_load(cand, fit, here, ctx, gate, cands)
            if load is not None and load[0].label not in skip:
                cand, fit, verdict = load
                gain = base - weighted_sse(here - fit.pred, ctx.weights, ~ctx.train)
            elif simpler is None:
                kept = _prefer_nesting(cand, fit, verdict, here, ctx, gate, cands)
                if kept[0] is not cand and kept[0].label not in skip:
                    cand, fit, verdict = kept
                    gain = base - weighted_sse(here - fit.pred, ctx.weights, ~ctx.train)
            else:
                cand, fit, verdict = _prefer_simpler(cand, fit.alone(), verdict, here, ctx,
                                                     gate, simpler)
                gain = base - weighted_sse(here - fit.pred, ctx.weights, ~ctx.train)
                if cand.label in skip:   # the simpler effect is a finding already: no second
                    rejected.append((cand.label, ["already a finding; the rest of it is "
                                                  "refitted with that finding"]))
                    continue
            if trial is not None:
                for s_, t in zip(selected, trial[:-1]):
                    s_.fit = t.fit
            accepted = (cand, fit.alone(), verdict, gain)
            break
        if accepted is None and redo < 2 and np.any(lower < 0.5 * floor):
            # a candidate showed that some joint's floor was inflated by the effect it
            # explains: rank this round again with that joint weighted by the lower floor
            floor, redo = lower, redo + 1
            continue
        redo = 0
        round_ += 1
        if accepted is None:
            pair = _pair(failed, scored, selected, r0, ctx, gate)
            if pair is None:
                turned_down = failed
                break
            trial, verdicts = pair
            for s_, t in zip(selected, trial[:-2]):
                s_.fit = t.fit
            for t, verdict in zip(trial[-2:], verdicts):
                here = _without(t, trial, r0, ctx)
                gain = weighted_sse(here, ctx.weights, ~ctx.train) - weighted_sse(
                    here - t.fit.pred, ctx.weights, ~ctx.train)
                log.info("round %d: %s accepted beside %s", round_, t.cand.label,
                         next(o.cand.label for o in trial[-2:] if o is not t))
                selected.append(Selected(t.cand, t.fit, verdict, gain / base))
            r = backfit(selected, r0, ctx)
            floor = noise_floor(r, ctx)
            continue
        cand, fit, verdict, gain = accepted
        runner = next(((c.label, g / base) for g, c, _ in scored if c.effect != cand.effect),
                      None)
        rivals = _rivals((cand, fit, verdict), gain, scored, r, ctx, gate,
                         skip | {cand.label})
        selected.append(Selected(cand, fit, verdict, gain / base, rivals, runner))
        # a first finding is refitted too where the model's friction holds: it was fitted on
        # what that friction had held, and is sized again with the friction applied after it
        r = backfit(selected, r0, ctx) if len(selected) > 1 or holds(ctx) \
            else rest(ctx, r0, [fit])
        floor = noise_floor(r, ctx)
    if len(selected) > 1:  # the nonlinear parameters searched again with everything found
        backfit(selected, r0, ctx, sweeps=1, full=True)
        r = backfit(selected, r0, ctx)
        floor = noise_floor(r, ctx)
        if _relocate(selected, cands, r0, r, ctx, gate, rejected):
            r = backfit(selected, r0, ctx)
            floor = noise_floor(r, ctx)
    r, floor = _prune(selected, r0, r, floor, ctx, gate, rejected)
    # a finding whose refit came to rest on a bound of its physics or its search explains
    # nothing physical, however it was judged before the refit (a null log's wrist play, at a
    # 57 ms lead when judged, went to the search's 60 ms edge once refitted)
    bounded = [s for s in selected if s.fit.bound]
    if bounded:
        for s in bounded:
            selected.remove(s)
            rejected.append((s.cand.label, [f"refitted to a bound ({s.fit.bound})"]))
        r = backfit(selected, r0, ctx) if selected else rest(ctx, r0, [])
        floor = noise_floor(r, ctx)
    if any(s.fit.deflection and s.fit.first_order for s in selected):
        r = _polish(selected, r0, ctx)
        floor = noise_floor(r, ctx)
    ctx.weights = _weights(floor)
    return Outcome(selected, r, floor, rejected, turned_down)


def _pair(failed, scored, selected, r0, ctx, gate):
    """Two effects on one joint, each significant beside the other, that neither passes alone:
    (the trial, the pair's two verdicts) or None. Each alone is fitted with the other's
    signature in its residual, so both are sized wrong and neither generalises (a link's mass
    error and an asymmetric friction at the xArm6's shoulder: the friction's constant part
    takes up the weight's, and the tail, in other postures, shows the misfit). Tried only when
    a round accepts nothing: the PAIR_FAILED best turned-down candidates, each with the
    PAIR_PARTNERS candidates that remove most of what it leaves, refitted together with the
    findings so far. Each of the pair is judged on its own share, as any later finding is."""
    names = list(ctx.names)
    test = ~ctx.train
    found = [s.fit for s in selected]
    best, seen = None, set()
    for cand, fit, _ in failed[:PAIR_FAILED]:
        if cand.joint not in names:
            continue
        j = names.index(cand.joint)
        left = rest(ctx, r0, found + [fit.alone()])
        base = weighted_sse(left, ctx.weights, test)
        partners = []
        for _, other, other_fit in scored:
            if other.label == cand.label or not np.any(other_fit.pred[:, j]):
                continue
            refit = other.fit(left, ctx, other_fit.state or None)
            if refit is not None:
                gain = base - weighted_sse(left - refit.pred, ctx.weights, test)
                if gain > 0:
                    partners.append((gain, other, refit))
        partners.sort(key=lambda x: -x[0])
        for _, other, other_fit in partners[:PAIR_PARTNERS]:
            key = frozenset((cand.label, other.label))
            if key in seen:
                continue
            seen.add(key)
            trial = [_Trial(s.cand, s.fit) for s in selected] + [
                _Trial(cand, fit.alone()), _Trial(other, other_fit.alone())]
            left_both = backfit(trial, r0, ctx)
            verdicts = []
            for t in trial[-2:]:
                verdicts.append(_judged(_without(t, trial, r0, ctx), t.fit, r0, ctx, gate))
            log.info("pair %s + %s: %s", cand.label, other.label,
                     "passed" if all(v.passed for v in verdicts) else "rejected")
            if all(v.passed for v in verdicts):
                sse = weighted_sse(left_both, ctx.weights, test)
                if best is None or sse < best[0]:
                    best = (sse, trial, verdicts)
    return None if best is None else best[1:]


def _polish(selected, r0, ctx, sweeps: int = 2):
    """Make the reading-side findings exact: their predictions become the inverse dynamics at
    the corrected link angles, their size is refined by a Gauss-Newton step on that exact
    prediction, and the other findings are refitted around them. This is how a written model
    (and its profile) will replay the log."""
    for _ in range(sweeps):
        for s in selected:
            target = _without(s, selected, r0, ctx)
            if s.fit.deflection and s.fit.first_order:
                j, u, du, ddu = s.fit.deflection
                exact = exact_prediction(ctx, s.fit.deflection)
                slope = shift_regressor(ctx, j, u, du, ddu)   # d prediction / d scale
                w, m = ctx.weights, ctx.train
                den = float((slope[m] ** 2 * w).sum())
                step = float(((target - exact)[m] * slope[m] * w).sum()) / den if den else 0.0
                alpha = 1.0 + step
                scaled = (j, alpha * u, alpha * du, alpha * ddu)
                s.fit = s.fit.rescaled(alpha, exact_prediction(ctx, scaled))
            else:
                refit = s.cand.fit(target, ctx, s.fit.state or None)
                if refit is not None:
                    s.fit = refit
    return rest(ctx, r0, (s.fit for s in selected))


def _relocate(selected, cands, r0, r, ctx, gate, rejected) -> bool:
    """Each finding of a RELOCATABLE effect moved to another location of that effect where,
    with every other finding refitted beside it, the held-out residual is lower by
    RELOCATE_GAIN of it and the moved finding passes the gate on its own share; True if any
    moved. A location is chosen when found, against the residual of that round: on a
    second-plant xArm6 with link 3 at 0.76 of its mass beside friction on every joint, link
    2's mass error was taken in round 3, before most frictions, and at 0.60 of its mass stood
    in for link 3's on joint 2. Once everything was found, link 3 in its place, refitted with
    the frictions, left 44% of the held-out residual that link 2 left; fitted alone on what
    the others leave it did worse than link 2 (the frictions held part of its torque), so
    every other location is tried with all refitted, the RELOCATE_TRIES best alone first. A
    location already found is not a place to move to."""
    moved = False
    test = ~ctx.train
    for k in range(len(selected)):
        s = selected[k]
        if s.cand.effect not in RELOCATABLE:
            continue
        taken = {o.cand.label for o in selected}
        here = _without(s, selected, r0, ctx)
        places = []
        for c in cands:
            if c.effect == s.cand.effect and c.label not in taken:
                fit = c.fit(here, ctx)
                if fit is not None and not fit.bound:
                    places.append((weighted_sse(here - fit.pred, ctx.weights, test), c, fit))
        places.sort(key=lambda x: x[0])
        now, best = weighted_sse(r, ctx.weights, test), None
        for _, c, fit in places[:RELOCATE_TRIES]:
            trial = [_Trial(o.cand, o.fit) for o in selected]
            trial[k] = _Trial(c, fit)
            left = backfit(trial, r0, ctx)
            sse = weighted_sse(left, ctx.weights, test)
            if sse < (1.0 - RELOCATE_GAIN) * now and (best is None or sse < best[0]):
                best = (sse, trial, left)
        if best is None:
            continue
        _, trial, left = best
        t = trial[k]
        verdict = _judged(_without(t, trial, r0, ctx), t.fit, r0, ctx, gate)
        log.info("%s moved to %s: held-out residual %.3g -> %.3g%s", s.cand.label,
                 t.cand.label, now, best[0], "" if verdict.passed else " (rejected)")
        if not verdict.passed:
            continue
        rejected.append((s.cand.label, [f"moved to {t.cand.label}, which leaves less"]))
        for o, tr in zip(selected, trial):
            o.fit = tr.fit
        # its share of what the others leave, as the link-side findings report theirs: the
        # share it was ranked by belonged to the location it left
        selected[k] = Selected(t.cand, t.fit, verdict, verdict.share)
        r, moved = left, True
    return moved


def _prune(selected, r0, r, floor, ctx, gate, rejected):
    """Backward elimination: once the others are refitted around it, a finding that no longer
    passes the gate on its own share of the residual (it was absorbing another effect's
    signature) is dropped, the weakest first, and the rest refitted."""
    while len(selected) > 1:
        ctx.weights = _weights(floor)
        verdicts = [judge(r + s.fit.pred, s.fit, ctx, gate) for s in selected]
        failing = [(v.share, k) for k, v in enumerate(verdicts) if not v.passed]
        if not failing:
            for s, v in zip(selected, verdicts):
                s.verdict = v
            break
        _, k = min(failing)
        gone = selected.pop(k)
        rejected.append((gone.cand.label, ["dropped once the other findings were refitted: "
                                           + "; ".join(verdicts[k].reasons)]))
        r = backfit(selected, r0, ctx)
        floor = noise_floor(r, ctx)
    return r, floor
