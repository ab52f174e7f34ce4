"""Human sources behind one interface: ``act(td) -> (action [B, A], intervene [B, 1])``, ``reset(mask)``."""

from codriver.collectors.humans.base import Expert, HumanSource
from codriver.collectors.humans.experts import (
    SCENARIO_EXPERTS,
    AutopilotExpert,
    ExpertPolicy,
    road_edge_trigger,
    scenario_expert,
)
from codriver.collectors.humans.participants import (
    ParticipantPopulation,
    ParticipantRanges,
    TimeToCollisionTrigger,
    sample_participants,
)
from codriver.collectors.humans.population import DriverParams, HumanPopulation, PopulationRanges, sample_drivers
from codriver.collectors.humans.real import KeyboardHuman, KeyboardWindow, PygameJoystick, Rate, WheelHuman
from codriver.collectors.humans.recorded import RecordedHuman, split_episodes
from codriver.collectors.humans.simulated import AnyTrigger, DeviationTrigger, SimulatedHuman, StateTrigger

__all__ = [
    "SCENARIO_EXPERTS",
    "AnyTrigger",
    "AutopilotExpert",
    "DeviationTrigger",
    "DriverParams",
    "ExpertPolicy",
    "Expert",
    "HumanPopulation",
    "HumanSource",
    "KeyboardHuman",
    "KeyboardWindow",
    "ParticipantPopulation",
    "ParticipantRanges",
    "PopulationRanges",
    "PygameJoystick",
    "Rate",
    "RecordedHuman",
    "SimulatedHuman",
    "StateTrigger",
    "TimeToCollisionTrigger",
    "WheelHuman",
    "road_edge_trigger",
    "scenario_expert",
    "sample_participants",
    "sample_drivers",
    "split_episodes",
]
