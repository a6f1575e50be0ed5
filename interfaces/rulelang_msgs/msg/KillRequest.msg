# Ask the dispatcher to kill running instances (RoboGraph's "PN cancellation" message).
string net
# The instance id (from NetStatus); 0 kills every running instance of `net`.
int64 instance
# The requester may kill instances it owns, or any of strictly lower priority.
string owner
int32 priority
