# A tidemark sweep as a Kubernetes Indexed Job: each of `completions` pods
# runs one shard (JOB_COMPLETION_INDEX, from 0, with --shards equal to
# completions) and appends every finished case to its own JSON-lines file on
# a shared volume; a pod that is restarted resumes where it stopped
# (--resume). The second Job merges the shards into the table the
# unsharded sweep writes; apply it once the first has completed:
#
#   kubectl apply -f deploy/kubernetes/sweep-job.yaml   # both Jobs
#   kubectl wait --for=condition=complete job/tidemark-sweep --timeout=24h
#   kubectl logs job/tidemark-merge
#
# The merge Job waits in its own init container for every shard's pod to
# have finished (the sweep Job's completion), so applying both at once is
# safe. The image is yours to build: any image with the `tidemark` binary
# (`cargo build --release`) and the repository's scenes/ under /tidemark.
#
# Resources of one case, measured on a 2-core x86-64 machine (no GPU):
# projected source 1 core, 14 MB peak, about 6 s for the whole two_hop;
# rendered source (lavapipe) about 1.8 cores, 231 MB peak, about 15 minutes.
apiVersion: batch/v1
kind: Job
metadata:
  name: tidemark-sweep
spec:
  completionMode: Indexed
  completions: 10          # N shards; keep --shards below equal to it
  parallelism: 10
  backoffLimitPerIndex: 3  # a failed shard retries and resumes
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: tidemark:latest
          workingDir: /tidemark
          command: ["sh", "-c"]
          args:
            - >-
              tidemark sweep scenes/two_hop.ron
              --seeds 100 --control-noise "realistic;realistic*2"
              --shards 10
              --cases /results/shard-$JOB_COMPLETION_INDEX.jsonl --resume
          env:
            - name: RAYON_NUM_THREADS
              value: "1"
          resources:
            requests: {cpu: "1", memory: 64Mi}    # projected; rendered: cpu 2, memory 512Mi
            limits: {memory: 256Mi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: tidemark-results}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: tidemark-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      serviceAccountName: tidemark-merge   # may read Jobs (to wait for the sweep)
      initContainers:
        - name: wait-for-sweep
          image: bitnami/kubectl:latest
          command: ["kubectl", "wait", "--for=condition=complete", "job/tidemark-sweep", "--timeout=48h"]
      containers:
        - name: merge
          image: tidemark:latest
          command: ["sh", "-c"]
          args:
            - tidemark sweep merge /results/shard-*.jsonl --out /results/sweep.csv
          resources:
            requests: {cpu: 100m, memory: 32Mi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: tidemark-results}
