# How far one joint may be from its setpoint. 0 leaves the server's default in place; a
# negative value removes the check for that quantity.

string name
float64 position  # rad or m
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2
