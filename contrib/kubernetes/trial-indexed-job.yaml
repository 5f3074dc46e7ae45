# One shard of a trial run per pod of a Kubernetes indexed Job (completionMode: Indexed).
# Kubernetes sets JOB_COMPLETION_INDEX (0-based) in each pod; `--shard auto/4` reads it and
# refuses an index outside 0..3, so `completions` and the N of auto/N must agree. Every pod
# writes to its own directory on a volume all pods share; afterwards, on any pod or node:
#   trial merge /data/out/shard-* --out /data/out/merged
# Change the image, the claim and the scenario to yours.
apiVersion: batch/v1
kind: Job
metadata:
  name: trial-shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: trial
          image: trial:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec trial run /data/scenarios/table3.toml
              --shard "auto/4"
              --threads 2
              --out "/data/out/shard-${JOB_COMPLETION_INDEX}"
              --resume --quiet
          resources:
            requests:
              cpu: "2"
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: trial-data
