# One change of a net instance: published on every start, evolution, end and kill.
builtin_interfaces/Time stamp
# start, evolve, end, kill, timeout_dropped
string event
int64 instance
string net
# The instance that started this one; 0: started by the dispatcher or by a run request.
int64 parent
# Ids of the marked places after the change (binary nets: a set).
string[] marking
# Id of the transition that fired (empty for start, end by kill).
string transition
# What made it fire: the event name, "timeout:<timer>", "ended:<net>" or "immediate".
string cause
# Version of the bundle the instance runs on (instances keep the one they started with).
string bundle_version
