# Every object perception has recognized so far, the full set on every change.

std_msgs/Header header          # frame map; stamp when the set was published
RecognizedObject[] objects      # each id at most once
