"""The FMI 2.0 co-simulation slave script of the single-track FMU (pythonfmu): the version-independent
slave :class:`~bayesval.vehicles.single_track_fmu.slave.SingleTrackSlave` on pythonfmu's ``Fmi2Slave``."""

from pythonfmu import Fmi2Slave

from bayesval.vehicles.fmu_export import pin_namespace
from bayesval.vehicles.single_track_fmu.slave import SingleTrackSlave

pin_namespace(globals())


class SingleTrack(SingleTrackSlave, Fmi2Slave):
    """The single-track tractor-semitrailer model (bayesval's abstract model), FMI 2.0."""
