"""The FMI 3.0 co-simulation slave script of the single-track FMU (pythonfmu3): the version-independent
slave :class:`~bayesval.vehicles.single_track_fmu.slave.SingleTrackSlave` on pythonfmu3's ``Fmi3Slave``."""

from pythonfmu3 import Fmi3Slave

from bayesval.vehicles.single_track_fmu.slave import SingleTrackSlave


class SingleTrack(SingleTrackSlave, Fmi3Slave):
    """The single-track tractor-semitrailer model (bayesval's abstract model), FMI 3.0."""
