# Ask the dispatcher to run a net (RoboGraph's "PN execution" message).
# Name of the net, as in the bundle's manifest.
string net
# Who asks: an owner may only kill the instances it started. Empty: an outside client.
string owner
# serial: wait until the owner's previous run of this net ends; parallel: start at once.
string mode
# Start data of the run: a JSON object {input name: value}; empty means {}.
string args_json
