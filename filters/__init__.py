"""SLAM filters behind one interface, and the belief observation wrapper."""
