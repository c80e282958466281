"""The neighbour-report fields of `Measurements`: what each neighbour reports of itself (its speed, turn rate and
per-edge speed budget; a proximity neighbour's radius and speed limit). They are gathered per graph edge
(`sender_`) or proximity pair (`near_`) only for the readers that declare them (Law.reports,
SafetyFilter.reports): most laws read none. A leaf module, so the law contract and the sensor share the list."""

REPORTS = ("sender_speed", "sender_turn_rate", "sender_budget", "near_radius", "near_max_speed")
