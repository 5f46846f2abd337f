"""Reading runs back: statistics (``stats``), the report and its sections
(``report``), figures (``figures``), tables (``tables``), the complexity table
(``cost``) and MuJoCo rendering of evaluated flights (``render``).
"""
