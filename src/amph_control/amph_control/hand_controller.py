"""The hand controller's state machine: commands and predictions in, ramped setpoints out.

Plain Python, no rclpy (the node in hand_controller_node.py only converts messages).

States (the HandStatus constants)::

    open ──CLOSE/GRASP──▶ grasping ──arrived──▶ holding
      ▲                      │                     │
      └──arrived── opening ◀─┴───────OPEN──────────┘
    any ──STOP──▶ stopped  (frozen where the hand is; any command resumes)
    any ──POWER_DOWN──▶ powering_down ──arrived at zero──▶ powered_down (motors off)
    powered_down ──OPEN / CLOSE / GRASP──▶ motors on again

A grasp first pre-shapes (the table's GraspSequence): the thumb rotation ramps to the
grasp's opposition while the fingers stay where they are; once it is measured within the
sequence's tolerance (or its timeout after the setpoint got there, or at once without fresh
measurements) every motor ramps to the posture. The state is `grasping` throughout (the
message says which phase); STOP and POWER_DOWN pre-empt either phase.

Opening and powering down end when the motors are measured within `settle_tolerance_rad`
of the open posture (or `settle_timeout_s` after the setpoints got there, so a stuck finger
cannot keep the motors on): POWER_DOWN disables the motors only once the hand is open.

CLOSE picks the newest prediction whose image is at most `max_prediction_age_s` old and whose
confidence clears `confidence_threshold`; otherwise it says so in the status message and falls
back: `last_used` executes the last grasp used (or `default_grasp` when there is none yet),
`wait` waits up to `wait_timeout_s` for a confident prediction to arrive. GRASP executes the
named grasp at once. STOP freezes the setpoints at the measured motor positions (the ramped
setpoints when no recent measurement exists).

Times are seconds on one clock chosen by the caller (the node uses its ROS clock, so image
stamps and `now` are comparable).
"""

from dataclasses import dataclass
import math

from amph_common import ACTIONS, GRASPS

from amph_control.postures import MOTOR_NAMES, OPEN as OPEN_POSTURE

# States (same strings as amph_msgs/HandStatus).
OPEN = 'open'
GRASPING = 'grasping'
HOLDING = 'holding'
OPENING = 'opening'
STOPPED = 'stopped'
POWERING_DOWN = 'powering_down'
POWERED_DOWN = 'powered_down'
STATES = (OPEN, GRASPING, HOLDING, OPENING, STOPPED, POWERING_DOWN, POWERED_DOWN)

FALLBACKS = ('last_used', 'wait')


@dataclass(frozen=True)
class Status:
    """What /hand/status carries."""

    state: str
    active_grasp: str
    source: str
    message: str
    motors_enabled: bool


@dataclass(frozen=True)
class Prediction:
    """One classifier decision: grasp name, its confidence and the image's stamp (s)."""

    grasp: str
    confidence: float
    stamp: float


class HandController:
    """The state machine; feed it commands, predictions, motor states and clock ticks."""

    def __init__(self, table, confidence_threshold=0.6, max_prediction_age_s=1.0,
                 fallback='last_used', default_grasp='cylindrical', wait_timeout_s=3.0,
                 measured_timeout_s=0.5, settle_tolerance_rad=0.1, settle_timeout_s=2.0,
                 now=0.0):
        if fallback not in FALLBACKS:
            raise ValueError(f'fallback must be one of {", ".join(FALLBACKS)}, got {fallback!r}')
        if default_grasp and default_grasp not in GRASPS:
            raise ValueError(f'default_grasp must be one of {", ".join(GRASPS)} or empty, '
                             f'got {default_grasp!r}')
        for name, value in (('confidence_threshold', confidence_threshold),
                            ('max_prediction_age_s', max_prediction_age_s),
                            ('wait_timeout_s', wait_timeout_s),
                            ('measured_timeout_s', measured_timeout_s),
                            ('settle_tolerance_rad', settle_tolerance_rad),
                            ('settle_timeout_s', settle_timeout_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        self.table = table
        self.confidence_threshold = float(confidence_threshold)
        self.max_prediction_age_s = float(max_prediction_age_s)
        self.fallback = fallback
        self.default_grasp = default_grasp or ''
        self.wait_timeout_s = float(wait_timeout_s)
        self.measured_timeout_s = float(measured_timeout_s)
        self.settle_tolerance_rad = float(settle_tolerance_rad)
        self.settle_timeout_s = float(settle_timeout_s)
        self._arrived_at = None        # when the ramp reached the target (opening, powering down)
        self._phases = []              # grasp phases still to come (the posture)
        self._grasp_message = ''
        self._rates_for = None         # (target, speed) the per-motor ramp rates are for
        self._rates = []

        open_posture = table[OPEN_POSTURE]
        self.setpoints = list(open_posture.targets)
        self.target = tuple(open_posture.targets)
        self.speed = open_posture.speed
        self.state = OPEN
        self.active_grasp = ''
        self.source = ''
        self.message = 'hand open, ready'
        self.motors_enabled = True
        self.last_used = ''
        self.predictions = []          # newest last, bounded
        self.measured = None
        self.measured_time = None
        self.waiting_until = None      # CLOSE pending a confident prediction (fallback wait)
        self.waiting_source = ''
        self.started = False           # no command or measurement yet
        self._last_step = float(now)
        self.version = 0               # incremented whenever the status changes

    # ---------------------------------------------------------------- status

    def status(self):
        """Return the current Status."""
        return Status(self.state, self.active_grasp, self.source, self.message,
                      self.motors_enabled)

    def _set(self, state=None, message=None, source=None, active_grasp=None,
             motors_enabled=None):
        before = self.status()
        if state is not None:
            self.state = state
        if message is not None:
            self.message = message
        if source is not None:
            self.source = source
        if active_grasp is not None:
            self.active_grasp = active_grasp
        if motors_enabled is not None:
            self.motors_enabled = motors_enabled
        if self.status() != before:
            self.version += 1

    # ---------------------------------------------------------------- inputs

    def add_prediction(self, grasp, confidence, stamp, now):
        """Record a classifier decision; returns an error string for bad input, else None."""
        key = str(grasp).strip().lower()
        if key not in GRASPS:
            return f'prediction ignored: unknown grasp {grasp!r}'
        if not (math.isfinite(confidence) and 0.0 <= confidence <= 1.0):
            return f'prediction ignored: confidence {confidence!r} is not in [0, 1]'
        if not math.isfinite(stamp) or stamp <= 0.0:
            stamp = now                # zero stamp: treat as "now"
        self.predictions.append(Prediction(key, float(confidence), float(stamp)))
        del self.predictions[:-32]
        if self.waiting_until is not None:
            chosen = self.choose_prediction(now)
            if chosen is not None:
                self.waiting_until = None
                self._grasp(chosen.grasp, self.waiting_source,
                            f'{chosen.grasp} grasp (classifier, '
                            f'{chosen.confidence:.0%} confident)')
        return None

    def set_measured(self, positions, now):
        """Record measured motor positions (MOTOR_NAMES order); error string or None."""
        if len(positions) != len(MOTOR_NAMES):
            return f'motor states ignored: expected {len(MOTOR_NAMES)} positions'
        if not all(math.isfinite(p) for p in positions):
            return 'motor states ignored: a position is not finite'
        self.measured = tuple(float(p) for p in positions)
        self.measured_time = float(now)
        if not self.started and self.state == OPEN:
            # Start from where the hand really is and open from there at the open speed.
            self.started = True
            self.setpoints = list(self.table.clamp(self.measured))
            if not self._arrived():
                self._set(state=OPENING, message='opening from the start-up position')
        return None

    def command(self, action, grasp='', source='', now=0.0):
        """Apply one command, given as an ACTIONS name or HandCommand constant.

        Returns an error string for bad input, else None.
        """
        if isinstance(action, int) and not isinstance(action, bool):
            if not 0 <= action < len(ACTIONS):
                return self._refuse(f'unknown action {action}', source)
            action = ACTIONS[action]
        action = str(action).strip().lower()
        source = str(source or 'unknown')
        self.started = True
        if action == 'stop':
            return self._stop(source, now)
        if action == 'power_down':
            self.waiting_until = None
            if self.state == POWERED_DOWN:
                self._set(source=source, message='already powered down')
                return None
            self._move(OPEN_POSTURE, POWERING_DOWN, '', source, 'powering down: opening')
            self.target = self.table.clamp((0.0,) * len(MOTOR_NAMES))   # fully open: slack
            return None
        if action == 'open':
            self.waiting_until = None
            self._move(OPEN_POSTURE, OPENING, '', source, 'opening')
            if self._arrived() and self._settled(now):
                self._set(state=OPEN, message='hand open')
            return None
        if action == 'grasp':
            key = str(grasp).strip().lower()
            if key not in GRASPS:
                return self._refuse(f'unknown grasp {grasp!r}; valid: {", ".join(GRASPS)}',
                                    source)
            self.waiting_until = None
            self._grasp(key, source, f'{key} grasp ({source})')
            return None
        if action == 'close':
            return self._close(source, now)
        return self._refuse(f'unknown action {action!r}', source)

    # ---------------------------------------------------------------- decisions

    def choose_prediction(self, now):
        """Return the newest recent, confident prediction, or None."""
        for prediction in reversed(self.predictions):
            age = now - prediction.stamp
            if age > self.max_prediction_age_s:
                continue
            if prediction.confidence >= self.confidence_threshold:
                return prediction
        return None

    def _why_no_prediction(self, now):
        if not self.predictions:
            return 'no grasp prediction yet'
        newest = max(self.predictions, key=lambda p: p.stamp)
        if now - newest.stamp > self.max_prediction_age_s:
            return f'newest prediction is {now - newest.stamp:.1f} s old'
        return (f'prediction not confident ({newest.grasp} {newest.confidence:.0%} < '
                f'{self.confidence_threshold:.0%})')

    def _close(self, source, now):
        if self.state in (GRASPING, HOLDING):
            self._set(source=source, message=f'already closed ({self.active_grasp})')
            return None
        chosen = self.choose_prediction(now)
        if chosen is not None:
            self._grasp(chosen.grasp, source,
                        f'{chosen.grasp} grasp (classifier, {chosen.confidence:.0%} confident)')
            return None
        why = self._why_no_prediction(now)
        if self.fallback == 'wait':
            self.waiting_until = now + self.wait_timeout_s
            self.waiting_source = source
            self._set(source=source, message=f'{why}: waiting for a confident prediction')
            return None
        fallback = self.last_used or self.default_grasp
        if not fallback:
            self._set(source=source, message=f'{why} and no grasp used yet: not closing')
            return None
        self._grasp(fallback, source, f'{why}: using the last grasp, {fallback}'
                    if self.last_used else f'{why}: using the default grasp, {fallback}')
        return None

    def _grasp(self, grasp, source, message):
        self.last_used = grasp
        phases = self.table.sequence.phases(
            self.setpoints, self.table.clamp(self.table[grasp].targets))
        self._grasp_message = message
        self._move(grasp, GRASPING, grasp, source,
                   f'{message}: pre-shaping the thumb' if len(phases) > 1 else message)
        self.target, self._phases = phases[0], phases[1:]

    def _move(self, posture_name, state, active_grasp, source, message):
        self._arrived_at = None
        self._phases = []
        posture = self.table[posture_name]
        self.target = self.table.clamp(posture.targets)
        self.speed = posture.speed
        self._set(state=state, message=message, source=source, active_grasp=active_grasp,
                  motors_enabled=True)

    def _preshaped(self, now):
        """Return True once the pre-shape phase may end (measured there, or timed out)."""
        if self._arrived_at is None:
            self._arrived_at = now
        if not self._fresh(now) or now - self._arrived_at >= self.table.sequence.timeout_s:
            return True
        return self.table.sequence.preshaped(self.measured, self.target)

    def _stop(self, source, now):
        self.waiting_until = None
        if self.state == POWERED_DOWN:
            self._set(source=source, message='stop: motors are already off')
            return None
        fresh = self._fresh(now)
        where = self.table.clamp(self.measured) if fresh else tuple(self.setpoints)
        self.setpoints = list(where)
        self.target = tuple(where)
        self._phases = []
        self._set(state=STOPPED, source=source, message=f'stopped ({source})')
        return None

    def _refuse(self, reason, source):
        self._set(source=str(source or 'unknown'), message=f'refused: {reason}')
        return reason

    # ---------------------------------------------------------------- ramp

    def _fresh(self, now):
        return (self.measured is not None and self.measured_time is not None
                and now - self.measured_time <= self.measured_timeout_s)

    def _settled(self, now):
        """Return True once the motors are measured at the target (or waiting timed out).

        Without fresh measurements (no driver or simulator), the ramp's arrival counts.
        """
        if self._arrived_at is None:
            self._arrived_at = now
        if not self._fresh(now) or now - self._arrived_at >= self.settle_timeout_s:
            return True
        return all(abs(m - t) <= self.settle_tolerance_rad
                   for m, t in zip(self.measured, self.target))

    def _arrived(self):
        return all(abs(s - t) <= 1e-9 for s, t in zip(self.setpoints, self.target))

    def step(self, now):
        """Advance the ramp to time `now`; return the setpoints (MOTOR_NAMES order)."""
        dt = max(0.0, float(now) - self._last_step)
        self._last_step = float(now)
        if self.waiting_until is not None and now > self.waiting_until:
            self.waiting_until = None
            self._set(message=f'no confident prediction within {self.wait_timeout_s:g} s: '
                      'not closing')
        if self.state != STOPPED and self.state != POWERED_DOWN:
            if self._rates_for != (self.target, self.speed):
                # Coordinated ramp: every motor arrives together, the farthest at `speed`.
                self._rates_for = (self.target, self.speed)
                distances = [abs(t - s) for s, t in zip(self.setpoints, self.target)]
                longest = max(distances) or 1.0
                self._rates = [self.speed * d / longest for d in distances]
            self.setpoints = [t if abs(t - s) <= r * dt else s + math.copysign(r * dt, t - s)
                              for s, t, r in zip(self.setpoints, self.target, self._rates)]
            if self._arrived():
                self.setpoints = list(self.target)
                if self.state == GRASPING and self._phases:
                    if self._preshaped(now):
                        self._arrived_at = None
                        self.target = self._phases.pop(0)
                        self._set(message=f'{self._grasp_message}: closing')
                elif self.state == GRASPING:
                    self._set(state=HOLDING, message=f'holding ({self.active_grasp})')
                elif self.state == OPENING and self._settled(now):
                    self._set(state=OPEN, message='hand open')
                elif self.state == POWERING_DOWN and self._settled(now):
                    self._set(state=POWERED_DOWN, motors_enabled=False,
                              message='powered down: motors off; open or grasp to re-enable')
        return tuple(self.setpoints)
