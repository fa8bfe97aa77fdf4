"""What every quadlink process shares: the MAVLink codec and framing, frames and geodesy, the
configuration tables' schema, fault counting and the command line's shell helpers."""
