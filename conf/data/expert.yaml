# collect demonstrations with the task's expert
source: expert
