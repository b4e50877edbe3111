"""Drives: built-in manoeuvres and the vehicle model that makes them."""
