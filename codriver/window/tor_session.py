"""``codriver-drive tor-study participant=<id>``: the take-over thesis' protocol (§5.1) for a person.

    codriver-drive tor-study participant=P01                          # keyboard, the study's 45-75 situations
    codriver-drive tor-study participant=P02 human=wheel record=tor_study/people
    codriver-eval tor-study tor_study/people runs=multirun/<date>/<time> checks=false

The person drives the situations of participant ``<id>`` of the study (the roads and TOR positions
that ``codriver-eval tor-study`` with the same ``seed``, ``participants_count``, ``situations`` and
``road_length_m`` gives that participant, or those of the participants already under ``record``),
one after the other in a ``TorWindow``: the autopilot drives while a reading task covers the road;
at the take-over request a tone plays, the road appears and the heads-up line turns red; the person
takes over and drives to the end of the segment (or off the road, or out of time).

Written as it happens under ``<record>/<id>``: a demonstration stream of every step from the
request on (observation, the person's action, J, the situation's slot), with a ``tor_records``
stream inside it of the env's TOR manager record of each situation as it ends (outcome, reaction
time and method, average speed, road id, TOR position: what the synthetic participants record);
``codriver-eval tor-study`` reads both, and ``algo.demonstrations.path=<record>`` trains folds on them.

With the keyboard, steering and pedals ramp at ``2 * reaction_threshold`` per control step at
least, so that the first step of a key press already counts as the reaction, as a pedal touch does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import torch
from torchrl.envs import ExplorationType, set_exploration_type, step_mdp

from codriver.collectors.demonstration_stream import DemonstrationStream
from codriver.collectors.guidance import HumanGuidance, NeutralPolicy
from codriver.collectors.humans.tor_population import RECORD_FIELDS, Situations, describe_situations
from codriver.envs import OUTCOMES
from codriver.eval.cli import parse_command_line
from codriver.eval.tor_pipeline import (
    RECORD_STREAM,
    SituationArgs,
    is_participant,
    load_participants,
    tor_record_fields,
)
from codriver.keys import ACTION, DONE, HUMAN_INTERVENE, INFO, NEXT, OBSERVATION
from codriver.window.humans import input_source
from codriver.window.tor_window import READING_TEXT_DEFAULT, TorWindow

PROG = "codriver-drive tor-study"
EXAMPLE = "codriver-drive tor-study participant=P01"
KEYBOARD_RAMPS = ("steer_rate", "pedal_rate")


def participant_index(participant: str, count: int) -> int:
    """The index of ``participant`` (``P01`` ... ``P<count>``, ``participant_id``'s form)."""
    if not (participant[:1] == "P" and participant[1:].isdigit() and 1 <= int(participant[1:]) <= count):
        raise ValueError(f"participant={participant}: expected P01 ... P{count:02d} (participants_count={count})")
    return int(participant[1:]) - 1


def frame_fields(obs_dim: int, action_dim: int) -> dict[str, tuple[torch.dtype, tuple[int, ...]]]:
    """The fields of a session's frames: what the imitation loops read, with J and the situation."""
    return {
        "observation": (torch.float32, (obs_dim,)),
        "action": (torch.float32, (action_dim,)),
        "human.intervene": (torch.bool, (1,)),
        "slot": (torch.int64, ()),
    }


class TorStudySession:
    """A person (``source``, at ``window``) driving ``slots`` of ``situations`` in the one-slot ``env``,
    each step from the request on and each situation's TOR record streamed under ``directory``.

    ``metadata``: the frames stream's header (``driver`` = the participant id, ``scenario`` tor,
    the situations); ``pause_s``: seconds of reading before each situation's car sets off.
    """

    def __init__(
        self,
        env,
        window: TorWindow,
        source,
        situations: Situations,
        slots: list[int],
        directory: str | Path,
        metadata: dict,
        *,
        pause_s: float = 3.0,
    ) -> None:
        self.env, self.window, self.source = env, window, source
        self.situations, self.slots, self.pause_s = situations, list(slots), pause_s
        spec = env.action_spec_unbatched
        self.guided = HumanGuidance(NeutralPolicy(spec), source, action_spec=spec)
        obs_dim, action_dim = int(env.observation_spec[OBSERVATION].shape[-1]), int(env.action_spec.shape[-1])
        directory = Path(directory)
        self.frames = DemonstrationStream(directory, frame_fields(obs_dim, action_dim), metadata)
        self.records = DemonstrationStream(
            directory / RECORD_STREAM, tor_record_fields(env), {"driver": metadata["driver"], "scenario": "tor"}
        )
        window.driver = lambda: ("you drive" if source.in_control else "TAKE OVER", bool(source.in_control))

    def drive_situation(self, index: int) -> dict[str, float] | None:
        """Drive situation ``slots[index]`` to its end, after ``pause_s`` of its reading task with
        the car standing; its TOR record (None if the window closed first)."""
        slot, window = self.slots[index], self.window
        self.env.set_seed(self.situations.env_seed + slot)  # slot ``slot``'s draws (codriver.envs.rng)
        td = self.env.reset()
        window.new_situation(f"situation {index + 1} of {len(self.slots)} starts")
        for _ in range(round(self.pause_s / window.rate.period_s)):
            if window.closed:
                return None
            window.tick()
        window.new_situation(f"situation {index + 1} of {len(self.slots)}")
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            while not window.closed:
                td = self.guided(td)
                issued = bool(td.get((INFO, "tor_issued"))[0, 0])
                step = self.env.step(td)
                window.applied()
                if issued:
                    self.frames.append(
                        {
                            "observation": td.get(OBSERVATION)[0],
                            "action": td.get(ACTION)[0],
                            "human.intervene": td.get(HUMAN_INTERVENE)[0],
                            "slot": torch.tensor(slot),
                        }
                    )
                if bool(step.get((NEXT, DONE))[0, 0]):
                    info = step.get((NEXT, INFO))
                    record = {name: info.get(name)[0, 0] for name in RECORD_FIELDS}
                    self.records.append({**record, "slot": torch.tensor(slot)})
                    return {name: value.item() for name, value in record.items()}
                td = step_mdp(step, exclude_action=True)
        return None

    def run(self) -> list[dict[str, float]]:
        """Every situation in turn (until the window closes); their TOR records."""
        records = []
        for index in range(len(self.slots)):
            record = self.drive_situation(index)
            if record is None:
                break
            records.append(record)
        return records


@dataclass
class TorDriveArgs(SituationArgs):
    """``codriver-drive tor-study`` keys: ``participant`` the id (P01 ... P<participants_count>), whose
    situations are driven; ``record`` the study's directory (the session goes to ``<record>/<id>``);
    ``human`` keyboard, wheel or gamepad; ``count`` how many of their situations (0: all, the
    protocol; fewer for a practice run); ``pause_s`` the reading before each car sets off; ``reading`` a text file for
    the reading task (default: a built-in text); ``sound`` the alert tone."""

    participant: str = "P01"
    record: str = "tor_study/people"
    human: str = "keyboard"
    count: int = 0
    pause_s: float = 3.0
    reading: Optional[str] = None
    sound: bool = True
    size_px: int = 640
    view_m: float = 120.0


def study_session(args: TorDriveArgs, *, control_hz: float | None = None) -> TorStudySession:
    """The session ``args`` describe: the participant's situations (those of the participants already
    under ``record`` when there are any), a ``TorWindow`` on a one-slot TOR env and the input."""
    directory = Path(args.record)
    known = directory.is_dir() and any(is_participant(p) for p in directory.iterdir())
    situations = load_participants(directory)[0] if known else args.study_situations()
    index = participant_index(args.participant, len(situations.counts))
    own = list(range(*situations.slots(index).indices(situations.total)))
    if args.count < 0:
        raise ValueError(f"count={args.count}: must be >= 0 (0: all of {args.participant}'s {len(own)} situations)")
    slots = own[: args.count or None]
    env = situations.env(batch_size=1)
    reading = READING_TEXT_DEFAULT if args.reading is None else Path(args.reading).read_text()
    window = TorWindow(
        env,
        reading=reading,
        sound=args.sound,
        control_hz=control_hz,
        size_px=args.size_px,
        view_m=args.view_m,
        title=f"{PROG}: {args.participant}",
    )
    base = getattr(env, "base_env", env)
    options = {}
    if args.human == "keyboard":
        cfg = base.scenario.cfg
        options = {name: max(2.0, 2 * cfg.reaction_threshold / cfg.dt_s) for name in KEYBOARD_RAMPS}
    source = input_source(args.human, window, base.scenario.cfg.action_layout, **options)
    metadata = {
        "driver": args.participant,
        "participant": args.participant,
        "scenario": "tor",
        "input": args.human,
        "protocol": "live",
        "situations": describe_situations(situations),
        "slots": [situations.slots(index).start, situations.slots(index).stop],
    }
    return TorStudySession(
        env, window, source, situations, slots, directory / args.participant, metadata, pause_s=args.pause_s
    )


def main(argv: list[str] | None = None) -> int:
    args = parse_command_line(
        list(argv or []),
        TorDriveArgs,
        prog=PROG,
        positional="participant",
        usage=__doc__ + "\n" + TorDriveArgs.__doc__,
        example=EXAMPLE,
    )
    session = study_session(args)
    torch.set_num_threads(1)
    try:
        records = session.run()
    finally:
        session.window.close()
    reached = sum(r["outcome"] == OUTCOMES.index("reached_end") for r in records)
    print(
        f"{PROG}: {args.participant} drove {len(records)} of {len(session.slots)} situations "
        f"({reached} reached the end); recorded {session.frames.rows} steps in {session.frames.path}"
    )
    return 0
