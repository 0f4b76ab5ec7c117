"""``poppy-coach demo``: the whole loop on this machine, nothing to set up.

The real service (``CoachService``) with pypot's dummy robot, zenoh over loopback, the
button on gpiozero's MockFactory, the voice written to WAV files (or only logged when
mute), everything kept in the output directory (its data directory):

1. **Teach**: a long press; a simulated therapist's hand (robot.simulated_hand) guides
   the compliant arms along the KERAAL robot's own move of the exercise; the recording
   ends on stillness and is saved as a new exercise (exercise 4).
2. **Expert demonstrations**: the robot demonstrates the new exercise and says "your
   turn"; a simulated Kinect host replays the KERAAL expert's correct executions (standing
   in for the therapist), one per window the robot's cues open.
3. **Learn**: the model is learned on the spot, checked by leave-one-out, and the exercise
   joins the programme (programme.json).
4. **Coach**: the service is restarted (everything learned is read back from the data
   directory); the programme is set to the new exercise alone, as a therapist would with
   ``poppy-coach programme remove``; a short press starts a session in which a simulated
   patient performs real KERAAL repetitions (correct and erroneous), scored and advised;
   the records and the therapist's report are written.

``speed`` plays the robot's demonstrations and the recordings that many times faster (the
hand guides at its own pace: teaching is recorded in real time).
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from poppy_coach.config import (ButtonConfig, Config, ExerciseEntry, RecordsConfig, RobotConfig,
                                SessionConfig, VoiceConfig)
from poppy_coach.errors import InputError
from poppy_coach.paths import DATA_DIR, SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.session.coach import CoachSettings, State
from poppy_coach.session.patient import SimulatedPatient
from poppy_coach.skeleton.recording import Recording

log = logging.getLogger(__name__)

EXERCISES = ("CTK", "ELK", "RTK")
# The patient's repetitions, in order: correct, an error of the left arm, of the right arm,
# correct, correct (KERAAL group 3, participant 1).
DEMO_REPETITIONS = {
    ex: tuple(f"G3-{ex}-{kind}" for kind in ("C-0", "E1B1-0", "E1B2-0", "C-1", "C-2"))
    for ex in EXERCISES
}
# The expert's demonstrations: the correct executions (the only three of that participant;
# the patient's correct repetitions are among them, which the report's scores show).
EXPERT_DEMOS = {ex: tuple(f"G3-{ex}-C-{i}" for i in range(3)) for ex in EXERCISES}
# The KERAAL robot's own moves of each exercise, for the therapist's hand: up and back.
GUIDES = {"CTK": ("cacheTeteBras", "cacheTeteBrasRev"),
          "ELK": ("etirementLatGT", "etirementLatGTRev"),
          "RTK": ("rotationTroncG", "rotationTroncGRev")}
# Copies of the CTK recordings shipped with the package (ELK and RTK need shared/data).
PACKAGE_RECORDINGS = DATA_DIR / "demo"
LONG_PRESS = 2.5  # seconds the mock button is held for teach mode (between long and very long)


@dataclass
class DemoResult:
    out_dir: Path
    report: Path
    records: list[Path]
    speech_dir: Path | None
    duration: float  # seconds, from the session's button press to its end
    said: list[str] = field(default_factory=list)  # every sentence of the session, in order
    repetitions: list[dict] = field(default_factory=list)  # the session's repetition records
    end_reason: str = ""
    exercise: str = ""  # the taught exercise ("" when teaching failed)
    taught_said: list[str] = field(default_factory=list)  # every sentence while teaching
    teach_duration: float = 0.0  # seconds, from the long press to the model learned


def keraal_recordings(exercise: str, stems: tuple[str, ...]) -> list[Recording]:
    """KERAAL recordings: shared/data/keraal when present, else the package's copies."""
    recordings = []
    for stem in stems:
        shared = SHARED_DATA_DIR / "keraal" / "kinect" / exercise / f"{stem}.txt"
        copy = PACKAGE_RECORDINGS / f"{stem}.txt.gz"
        path = shared if shared.exists() else copy
        if not path.exists():
            raise InputError(shared, f"KERAAL recording not found (nor {copy})")
        recordings.append(read_recording(path))
    return recordings


def demo_recordings(exercise: str = "CTK") -> list[Recording]:
    """The patient's repetitions."""
    if exercise not in DEMO_REPETITIONS:
        raise InputError(None, f"no demo recordings for exercise {exercise!r} "
                               f"(choose {', '.join(DEMO_REPETITIONS)})")
    return keraal_recordings(exercise, DEMO_REPETITIONS[exercise])


def demo_config(out: Path, port: int, *, speed: float = 4.0, exercise: str = "CTK",
                language: str = "en", mute: bool = False) -> Config:
    """The demo's service configuration: dummy robot, loopback zenoh, data in ``out``."""
    from poppy_coach.link.zenoh_session import loopback_link

    return Config(
        robot=RobotConfig(simulator="dummy", speed=speed, teach_idle_stop=2.0),
        # the simulated patient moves ``speed`` times faster than the wall clock
        link=dataclasses.replace(loopback_link(port, listen=True, site="demo", robot="poppy"),
                                 max_pace=max(1.5, 1.5 * speed)),
        session=SessionConfig(programme=[ExerciseEntry(exercise, len(DEMO_REPETITIONS[exercise]))],
                              language=language, patient="demo-patient",
                              expert_demos=len(EXPERT_DEMOS[exercise])),
        voice=VoiceConfig(engine="none" if mute else "espeak-ng",
                          wav_dir=None if mute else str(out / "speech" / "teaching")),
        button=ButtonConfig(remote=False),
        records=RecordsConfig(data_dir=str(out)))


class WindowCue:
    """The simulated therapist's cue: True once for each demonstration window the coach
    opens ("go"), so that it performs one execution per window, then waits."""

    def __init__(self, service: Any):
        self.service = service
        self._last = 0

    def __call__(self) -> bool:
        from poppy_coach.session.expert_demos import Phase

        expert = self.service.coach.expert
        if expert is None or expert.phase is not Phase.RECORDING or \
                expert.window_number == self._last:
            return False
        self._last = expert.window_number
        return True


def run_stage(config: Config, settings: CoachSettings, source: Callable[[Any], Any], *,
              hold: float, before: Callable[[Any], Callable[[], None]] | None = None,
              timeout: float = 600.0) -> tuple[float, list[str]]:
    """Start the service, a simulated Kinect host publishing ``source(service)`` over
    zenoh, press the mock button for ``hold`` seconds, run until the coach is idle again,
    close everything. ``before(service)`` starts a helper (the hand) and returns its closer.
    Returns (seconds from the press to idle, every sentence said)."""
    from gpiozero.pins.mock import MockFactory

    from poppy_coach.link.host import Host
    from poppy_coach.link.zenoh_session import loopback_link, open_session
    from poppy_coach.session.service import CoachService

    service = CoachService(config, pin_factory=MockFactory(), keyboard=False, settings=settings)
    host_session = host = host_thread = None
    close_helper: Callable[[], None] | None = None
    stop = threading.Event()
    timer = threading.Timer(timeout, stop.set)
    try:
        service.start()
        if before is not None:
            close_helper = before(service)
        link = config.link
        port = int(link.listen[0].rsplit(":", 1)[1])
        host_session = open_session(loopback_link(port, listen=False, site=link.site,
                                                  robot=link.robot), lease=link.host_lease)
        host = Host(host_session, source(service), site=link.site, robot=link.robot,
                    speed=None)
        host_thread = threading.Thread(target=host.run, name="demo-host", daemon=True)
        host_thread.start()
        time.sleep(0.5)  # the host's liveliness token and first frames reach the robot
        started = time.monotonic()
        press(service.button, hold)
        timer.start()
        service.run(stop, until_idle=True)
        duration = time.monotonic() - started
        if stop.is_set():
            log.error("the demo did not finish within %.0f s", timeout)
        # Let the last sentences be written before the voice is closed.
        service.voice.wait_idle(30.0)
        said = [u.text for u in service.voice.history]
    finally:
        timer.cancel()
        if close_helper is not None:
            close_helper()
        # The service first: a host stopping under a running receiver is logged as lost,
        # which no real session's end is.
        service.close()
        if host is not None:
            host.stop()
            host_thread.join(5.0)
        if host_session is not None:
            host_session.close()
    return duration, said


def run_demo(out_dir: str | Path | None = None, *, speed: float = 4.0, exercise: str = "CTK",
             language: str = "en", mute: bool = False, timeout: float = 600.0) -> DemoResult:
    """Teach, demonstrate, learn, coach; returns where everything was written."""
    from poppy_coach.link.zenoh_session import free_tcp_port
    from poppy_coach.records import read_session
    from poppy_coach.report import write_report
    from poppy_coach.robot import load_move
    from poppy_coach.robot.simulated_hand import SimulatedHand, chain
    from poppy_coach.session.library import ExerciseLibrary
    from poppy_coach.session.programme import Programme

    if speed <= 0:
        raise InputError(None, f"speed must be positive, not {speed}")
    patient_recordings = demo_recordings(exercise)  # checks the exercise
    experts = keraal_recordings(exercise, EXPERT_DEMOS[exercise])
    guide = chain([load_move(name) for name in GUIDES[exercise]])
    out = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="poppy-coach-demo-"))
    out.mkdir(parents=True, exist_ok=True)
    config = demo_config(out, free_tcp_port(), speed=speed, exercise=exercise,
                         language=language, mute=mute)
    # A repetition lasts about 10 s of recording: waiting longer than that, sped up, means
    # the assessor missed it; the demo then ends rather than hangs.
    settings = CoachSettings.from_config(config.session,
                                         no_repetition_timeout_s=max(15.0, 60.0 / speed))
    library = ExerciseLibrary(out)
    before = set(library.taught())

    def hand(service: Any) -> Callable[[], None]:
        return SimulatedHand(service.robot, guide).start().close

    def therapist(service: Any) -> SimulatedPatient:
        return SimulatedPatient(experts, turn=WindowCue(service), speed=speed,
                                rest_seconds=1.0)

    teach_duration, taught_said = run_stage(config, settings, therapist, hold=LONG_PRESS,
                                            before=hand, timeout=timeout)
    new = [e for e in library.taught() if e not in before]
    programme = Programme(out, settings.programme)
    entries = programme.entries()
    taught = new[-1] if new else ""
    if not taught or taught not in [p.exercise for p in entries]:
        raise RuntimeError(f"the demo taught no exercise (see the log); output in {out}")
    # The new exercise alone, as `poppy-coach programme order/remove` would set it.
    for plan in entries:
        if plan.exercise != taught:
            programme.remove(plan.exercise)
    programme.add(taught, len(patient_recordings))

    def patient(service: Any) -> SimulatedPatient:
        return SimulatedPatient(patient_recordings,
                                turn=lambda: service.coach.state is State.WATCHING,
                                speed=speed)

    if not mute:  # each service numbers its sentences from 1: one folder each
        config = dataclasses.replace(config, voice=dataclasses.replace(
            config.voice, wav_dir=str(out / "speech" / "session")))
    duration, said = run_stage(config, settings, patient, hold=0.1, timeout=timeout)
    records = sorted((out / "sessions").glob("*.jsonl"))
    report = write_report(records, out / "report",
                          praise=settings.praise_threshold, replay=settings.replay_threshold)
    session = read_session(records[-1]) if records else None
    end = session.of_type("session_end") if session else []
    return DemoResult(out, report.html, records, None if mute else out / "speech", duration,
                      said, session.repetitions if session else [],
                      end[-1]["reason"] if end else "", taught, taught_said, teach_duration)


def press(button: Any, seconds: float) -> None:
    """A press of the mock button held ``seconds`` (a pull-up button pulls its pin low)."""
    if button is None:
        raise RuntimeError("the demo needs the mock button")
    button.pin.drive_low()
    time.sleep(seconds)
    button.pin.drive_high()
