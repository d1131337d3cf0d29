# `nudge train` as a Job: the whole job in one pod (learner, policy server
# and actors in process, over loopback), its store on its own claim: the
# alternative to the services, applied instead of them with
# `kubectl apply -k deploy/k8s/train` (the job file is ../jobs/nominal.toml).
# A Job's pod is immutable: delete the Job before applying a changed job
# (`kubectl -n nudge delete job nudge-train`). For the study, use args
# [reproduce, --quick, --out, /data/reproduce] instead.
apiVersion: batch/v1
kind: Job
metadata:
  name: nudge-train
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-train
    app.kubernetes.io/part-of: nudge
spec:
  backoffLimit: 3
  template:
    metadata:
      labels:
        app.kubernetes.io/name: nudge-train
        app.kubernetes.io/part-of: nudge
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        fsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: train
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          # --resume: a retried pod continues from the claim's newest checkpoint.
          args: ["train", "--config", "/jobs/job.toml", "--resume", "--quiet", "--metrics-listen", "0.0.0.0:9090"]
          ports:
            - name: metrics
              containerPort: 9090
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "4"
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: store
              mountPath: /data
            - name: job
              mountPath: /jobs
              readOnly: true
      volumes:
        - name: store
          persistentVolumeClaim:
            claimName: nudge-train-store
        - name: job
          configMap:
            name: nudge-job
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: nudge-train-store
  namespace: nudge
  labels:
    app.kubernetes.io/part-of: nudge
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 5Gi
