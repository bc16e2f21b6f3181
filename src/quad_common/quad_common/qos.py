"""QoS profiles of the contract (docs/design.md section 3).

Everything is reliable (lockstep loses nothing) and volatile: subscribers
request volatile durability so that any publisher matches, including a
command typed in a terminal.

Reliable delivery holds only within the writer's keep-last history: a
sample that the transport dropped while its reader was descheduled is
re-sent from there, or lost for good once newer samples pushed it out. The
500 Hz streams and ``/clock`` therefore keep 5,000 samples: 10 s at real
time, about 1.3 s of wall time in a lockstep run at 3-4x. Measured here
(``spraying``, lockstep, the recorder stopped with SIGSTOP mid-flight):
with 500 samples a 1 s stop lost 7,711 messages; with 5,000 a 2 s stop lost
none. The process memory is unchanged (acknowledged samples are not kept).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Streams at up to 500 Hz (odometry, wrench, setpoints, estimates).
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

#: Commands and events (setpoints, payload drops and flows, disturbances).
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: /clock: reliable so that a recorder gets every tick; a best-effort
#: subscriber (rclpy's time source) still matches.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: A state published once that late joiners must still get (e.g. the
#: scenario player's event count the simulator's start barrier waits for).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
