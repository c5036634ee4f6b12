"""The seed-stream tags: each seeded component draws from its own random stream,
``numpy.random.default_rng([seed, TAG])`` of the run's seed and the component's tag, so
that one component drawing more (a new sensor, a fault) leaves every other stream as it
was. Every tag is written here once and imported by its user; a test checks that they are
unique and that no module spells a tag of its own.

The values are contracts: a changed tag changes every flight drawn from it.

Pure Python (no numpy): every process may import it.
"""

from __future__ import annotations

START = 1  # world/core.py start_layout: the start grid's jitter and the headings
GNSS = 0x6E55  # sensors/gnss.py: the receivers' OU errors and heading noise
RANGEFINDER = 0x4A6E  # sensors/rangefinder.py: the rangefinder's noise
BAROMETER = 0xBA20  # sensors/barometer.py: the barometer's white noise and slow error
UVDAR = 0x0FDA  # world/sensing.py UvdarSensing: the measurements' noise
UVDAR_ID_SWAP = 0x5AA9  # world/sensing.py UvdarSensing: which measurements carry another's ID
UVDAR_PHANTOM = 0xFA15  # world/sensing.py UvdarSensing: phantom detections
UVDAR_BIAS = 0xB1A5  # world/sensing.py UvdarSensing: the persistent range and bearing biases
MEDIUM = 0x3ED1  # sensors/medium.py: the Wi-Fi medium's loss, delay and bursts
AVOIDANCE = 0xA5015  # world/avoidance.py: the loss of the shared predicted trajectories
SCHEDULE = 0x5CED  # world/schedule.py: each agent's control and radio phase
WIND = 0x817D  # world/wind.py: the seeded direction and the gusts

#: every tag by name
TAGS: dict[str, int] = {name: value for name, value in dict(globals()).items() if name.isupper() and isinstance(value, int)}
