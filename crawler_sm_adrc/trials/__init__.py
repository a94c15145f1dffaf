"""What a field trial leaves behind, and what is made of it, without ROS.

``bagread`` and ``bagwrite`` read and write rosbag2 bags (MCAP or sqlite3, crash-safe);
``recording`` is what crawler_record records and how it accounts for every message;
``analysis`` turns a bag into one analysed run (trajectory, errors, the paper's metrics);
``render`` writes the report's tables and figures, drawn by ``plots``, which the demo, the
comparison and the identification report share. The CLIs in ``crawler_sm_adrc.tools`` are thin
verbs over these modules.
"""
