# linemap on Kubernetes: one Indexed Job runs the tasks of a plan (each pod gets its index
# in JOB_COMPLETION_INDEX, which `linemap run-task` reads), and a second Job stitches.
# Kubernetes has no dependency between Jobs: apply the stitch Job once the tasks Job is
# complete. See docs/cluster.md.
#
#   linemap plan logs/ --out-dir run --method offline     # on the shared volume
#   # set completions below to the plan's task count
#   kubectl apply -f k8s-indexed-job.yaml -l linemap/step=tasks
#   kubectl wait --for=condition=complete --timeout=2h job/linemap-tasks
#   kubectl apply -f k8s-indexed-job.yaml -l linemap/step=stitch
#   kubectl logs job/linemap-stitch        # exit code 1 when an input failed (batch.json)
#
# The image must hold the linemap binary; the shared volume holds the logs and the plan's
# folder. Make the plan in /work (a pod of this image, or any machine that mounts the
# volume at /work): relative inputs are read relative to the folder the plan was made in.
apiVersion: batch/v1
kind: Job
metadata:
  name: linemap-tasks
  labels: { linemap/step: tasks }
spec:
  completionMode: Indexed
  completions: 4            # the plan's task count
  parallelism: 4
  backoffLimitPerIndex: 2   # a failed index is retried alone; a retry rewrites the same files
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: task
          image: registry.example.org/linemap:latest
          workingDir: /work
          command: ["linemap", "run-task", "run/plan.json"]
          env:
            - name: RAYON_NUM_THREADS   # match the CPU request (the plan's threads: 0)
              value: "1"
          resources:
            requests: { cpu: "1", memory: 2Gi }
            limits: { memory: 4Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: linemap-work   # ReadWriteMany, shared by every pod
---
apiVersion: batch/v1
kind: Job
metadata:
  name: linemap-stitch
  labels: { linemap/step: stitch }
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: stitch
          image: registry.example.org/linemap:latest
          workingDir: /work
          command: ["linemap", "stitch", "run/plan.json"]
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: linemap-work
