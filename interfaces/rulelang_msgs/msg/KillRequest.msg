# Ask the dispatcher to kill running instances (RoboGraph's "PN cancellation" message).
string net
# The instance id (from NetStatus); 0 kills every running instance of `net`.
int64 instance
# The requester may kill instances it owns, or any of strictly lower priority. A dispatcher
# with a policy ignores what a request says here: both come from the signing key's entry.
string owner
int32 priority
# Authentication (docs/security.md): the signing key's id, the requester's wall-clock time in
# nanoseconds since the epoch (against replay: newer than its last request, inside the
# dispatcher's window), and the Ed25519 signature over every other field.
string key_id
int64 stamp_ns
uint8[] signature
