"""Reduced-order physics of BOPTEST's ``multizone_office_simple_air`` by responsibility.

The public interface is :mod:`cases.emulators.multizone_office_simple_air`.
"""
